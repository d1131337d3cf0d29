# One NetworkPolicy per role: each admits only the callers of its gRPC
# port and, on the metrics port (9090), Prometheus: any pod of a namespace
# labelled nudge.io/prometheus=true (`kubectl label namespace monitoring
# nudge.io/prometheus=true`), or a pod labelled
# app.kubernetes.io/name=prometheus in this namespace. Kubelet probes come
# from the node and `kubectl port-forward` enters through the pod itself:
# neither is subject to these. Egress is not restricted.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: nudge-learner
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: nudge-learner
  policyTypes: ["Ingress"]
  ingress:
    # Actors push fragments; policy servers follow its checkpoints.
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/component: actor
        - podSelector:
            matchLabels:
              app.kubernetes.io/component: policy-server
      ports:
        - protocol: TCP
          port: 50051
    # Prometheus scrapes the metrics port.
    - from:
        - namespaceSelector:
            matchLabels:
              nudge.io/prometheus: "true"
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - protocol: TCP
          port: 9090
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: nudge-policy-server
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: nudge-policy-server
  policyTypes: ["Ingress"]
  ingress:
    # Actors ask it for the frozen policy's actions.
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/component: actor
      ports:
        - protocol: TCP
          port: 50052
    # Prometheus scrapes the metrics port.
    - from:
        - namespaceSelector:
            matchLabels:
              nudge.io/prometheus: "true"
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - protocol: TCP
          port: 9090
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: nudge-actor
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: nudge-actor
  policyTypes: ["Ingress"]
  # Actors serve nothing but their metrics.
  ingress:
    # Prometheus scrapes the metrics port.
    - from:
        - namespaceSelector:
            matchLabels:
              nudge.io/prometheus: "true"
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - protocol: TCP
          port: 9090
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: nudge-evaluator
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: nudge-evaluator
  policyTypes: ["Ingress"]
  ingress:
    # Evaluation clients: any pod of this namespace, or of a namespace
    # labelled nudge.io/evaluator-client=true (TLS and the token still
    # apply).
    - from:
        - podSelector: {}
        - namespaceSelector:
            matchLabels:
              nudge.io/evaluator-client: "true"
      ports:
        - protocol: TCP
          port: 50053
    # Prometheus scrapes the metrics port.
    - from:
        - namespaceSelector:
            matchLabels:
              nudge.io/prometheus: "true"
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - protocol: TCP
          port: 9090
