# The job file as a ConfigMap with a hashed name (nudge-job-<hash>): the
# pods that mount it name the hash, so a changed job rolls the learner.
# Used by the base (..) and the one-pod Job (../train); the adversary
# overlay (../adversary) replaces it.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: nudge
configMapGenerator:
  - name: nudge-job
    files:
      - job.toml=nominal.toml
generatorOptions:
  labels:
    app.kubernetes.io/part-of: nudge
