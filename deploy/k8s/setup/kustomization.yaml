# What outlives the services, applied once before them:
#   kubectl apply -k deploy/k8s/setup
# the namespace and the volumes. Kept out of ../kustomization.yaml so that
# `kubectl delete -k deploy/k8s` stops the services and keeps the data.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - namespace.yaml
  - volumes.yaml
labels:
  - pairs:
      app.kubernetes.io/managed-by: kustomize
