# For the Prometheus Operator: scrape the metrics port of every nudge pod
# (learner, policy server, evaluator, each actor, the one-pod Job), with
# the pod's role as the `role` label. Each actor has its own series (no
# Service fronts the actors, hence a PodMonitor). Your Prometheus must
# select this PodMonitor (kube-prometheus-stack: the label
# `release: <its release name>`, added with a kustomize overlay or
# `kubectl label`) and its namespace must carry nudge.io/prometheus=true
# for the NetworkPolicies to let it in.
apiVersion: monitoring.coreos.com/v1
kind: PodMonitor
metadata:
  name: nudge
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  selector:
    matchLabels:
      app.kubernetes.io/part-of: nudge
  podMetricsEndpoints:
    - port: metrics
      path: /metrics
      scheme: http
      interval: 15s
      relabelings:
        - sourceLabels: [__meta_kubernetes_pod_label_app_kubernetes_io_component]
          targetLabel: role
