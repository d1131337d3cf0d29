# A kustomize Component: the services running an adversary job
# (adversary.toml) instead of the nominal one. The learner reads the
# job's victim and serves it to the policy server, which follows the
# learner for every job kind: nothing else changes. Switched on in
# ../kustomization.yaml (uncomment `components: [adversary]`), then
#   kubectl apply -k deploy/k8s
# The learner rolls (a new nudge-job-<hash>) and starts the job in its own
# store (/data/runs/adversary); comment it out again to go back.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
configMapGenerator:
  - name: nudge-job
    namespace: nudge
    behavior: replace
    files:
      - job.toml=adversary.toml
