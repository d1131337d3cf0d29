# The policy server serves the job's victim (a frozen checkpoint, reloaded
# when the file changes) instead of following the learner: it must be the
# file adversary.toml names as `victim`.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: nudge-policy-server
  namespace: nudge
spec:
  template:
    spec:
      containers:
        - name: policy-server
          args:
            - policy-server
            - --checkpoint=/data/runs/nominal/checkpoint.safetensors
            - --listen=0.0.0.0:50052
            - --metrics-listen=0.0.0.0:9090
            - --tls-cert=/tls/tls.crt
            - --tls-key=/tls/tls.key
            - --token-file=/token/admin
            - --role-token=actor=/token/actor
            - --role-token=evaluation-client=/token/evaluation-client
            - --role-token=observer=/token/observer
