# Optional, for clusters with the Prometheus Operator (its PodMonitor kind
# is a CRD, so this stays out of the strictly validated base):
#   kubectl apply -k deploy/k8s/monitoring
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: nudge
resources:
  - podmonitor.yaml
labels:
  - pairs:
      app.kubernetes.io/managed-by: kustomize
