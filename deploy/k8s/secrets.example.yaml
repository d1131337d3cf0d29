# AN EXAMPLE, NOT A SECRET: replace every value before use, e.g.
#   nudge certs --out certs --hosts nudge-learner,nudge-policy-server,nudge-evaluator,localhost,127.0.0.1
#   kubectl -n nudge create secret generic nudge-token --from-file=token=certs/token
#   for s in learner policy-server evaluator; do
#     kubectl -n nudge create secret tls nudge-$s-tls --cert=certs/nudge-$s.pem --key=certs/nudge-$s.key
#   done
#   kubectl -n nudge create configmap nudge-ca --from-file=ca.pem=certs/ca.pem
# (or your own CA's files). The manifests mount these; the values below
# are placeholders that will not work.
apiVersion: v1
kind: Secret
metadata:
  name: nudge-token
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
type: Opaque
stringData:
  token: REPLACE-ME-with-the-output-of-openssl-rand-hex-32
---
apiVersion: v1
kind: Secret
metadata:
  name: nudge-learner-tls
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
type: kubernetes.io/tls
stringData:
  tls.crt: |
    -----BEGIN CERTIFICATE-----
    REPLACE-ME
    -----END CERTIFICATE-----
  tls.key: |
    -----BEGIN PRIVATE KEY-----
    REPLACE-ME
    -----END PRIVATE KEY-----
---
apiVersion: v1
kind: Secret
metadata:
  name: nudge-policy-server-tls
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
type: kubernetes.io/tls
stringData:
  tls.crt: |
    -----BEGIN CERTIFICATE-----
    REPLACE-ME
    -----END CERTIFICATE-----
  tls.key: |
    -----BEGIN PRIVATE KEY-----
    REPLACE-ME
    -----END PRIVATE KEY-----
---
apiVersion: v1
kind: Secret
metadata:
  name: nudge-evaluator-tls
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
type: kubernetes.io/tls
stringData:
  tls.crt: |
    -----BEGIN CERTIFICATE-----
    REPLACE-ME
    -----END CERTIFICATE-----
  tls.key: |
    -----BEGIN PRIVATE KEY-----
    REPLACE-ME
    -----END PRIVATE KEY-----
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: nudge-ca
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
data:
  ca.pem: |
    -----BEGIN CERTIFICATE-----
    REPLACE-ME
    -----END CERTIFICATE-----
