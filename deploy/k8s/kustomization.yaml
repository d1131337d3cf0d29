# kubectl apply -k deploy/k8s   (after replacing secrets.example.yaml's
# placeholders, or creating the Secrets and the CA ConfigMap yourself and
# removing it from this list)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: nudge
resources:
  - namespace.yaml
  - job-config.yaml
  - secrets.example.yaml
  - learner.yaml
  - policy-server.yaml
  - actor.yaml
  - evaluator.yaml
  - network-policy.yaml
labels:
  - pairs:
      app.kubernetes.io/managed-by: kustomize
