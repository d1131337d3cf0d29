# Only actors and policy servers reach the learner's gRPC port; its
# metrics port only from a Prometheus in the namespace. (Kubelet probes
# come from the node and are not subject to this.)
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
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - protocol: TCP
          port: 9090
