# A kustomize Component: the services running a defence job (defence.toml,
# adversarial training) instead of the nominal one. The learner reads the
# job's victim (π_nom to fine-tune) and attacker (the frozen π_adv) and
# serves the attacker to the policy server, which follows the learner for
# every job kind. Switched on in ../kustomization.yaml (`components:
# [defence]` in place of the commented-out adversary), then
#   kubectl apply -k deploy/k8s
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
configMapGenerator:
  - name: nudge-job
    namespace: nudge
    behavior: replace
    files:
      - job.toml=defence.toml
