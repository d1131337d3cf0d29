# The one-pod alternative to the services (job-train.yaml), after
# `kubectl apply -k deploy/k8s/setup`:
#   kubectl apply -k deploy/k8s/train
# It needs no Secrets (everything talks over loopback in one process).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: nudge
resources:
  - ../jobs
  - job-train.yaml
labels:
  - pairs:
      app.kubernetes.io/managed-by: kustomize
