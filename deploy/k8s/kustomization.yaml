# The services, after the namespace and the volumes (setup/) and the
# secret files (secrets/, made by `nudge certs`: README.md):
#   kubectl apply -k deploy/k8s/setup
#   kubectl apply -k deploy/k8s
# The Secrets and the CA ConfigMap are generated from the files in
# secrets/, which are not in the repository: until they are made, this
# does not render (kustomize names the missing file) and nothing is
# applied. Names are hashed (nudge-tokens-<hash>, nudge-job-<hash>, ...):
# a changed file makes a new object and rolls the pods that mount it, and
# a Secret made by hand under the plain name is never overwritten.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: nudge
resources:
  - jobs
  - learner.yaml
  - policy-server.yaml
  - actor.yaml
  - evaluator.yaml
  - network-policy.yaml
  - pdb.yaml
secretGenerator:
  # One token per role (the roles table in docs/services.md): servers mount them all
  # (admin is what --token-file admits), actors their own only.
  - name: nudge-tokens
    type: Opaque
    files:
      - admin=secrets/token
      - actor=secrets/token-actor
      - policy-server=secrets/token-policy-server
      - evaluation-client=secrets/token-evaluation-client
      - observer=secrets/token-observer
  - name: nudge-learner-tls
    type: kubernetes.io/tls
    files:
      - tls.crt=secrets/nudge-learner.pem
      - tls.key=secrets/nudge-learner.key
  - name: nudge-policy-server-tls
    type: kubernetes.io/tls
    files:
      - tls.crt=secrets/nudge-policy-server.pem
      - tls.key=secrets/nudge-policy-server.key
  - name: nudge-evaluator-tls
    type: kubernetes.io/tls
    files:
      - tls.crt=secrets/nudge-evaluator.pem
      - tls.key=secrets/nudge-evaluator.key
configMapGenerator:
  # The CA's certificate (public): what clients and probes trust.
  - name: nudge-ca
    files:
      - ca.pem=secrets/ca.pem
# An adversary job instead of the nominal one (adversary/): uncomment.
# components:
#   - adversary
generatorOptions:
  labels:
    app.kubernetes.io/part-of: nudge
labels:
  - pairs:
      app.kubernetes.io/managed-by: kustomize
