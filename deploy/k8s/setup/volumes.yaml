# The learner's store (checkpoints, snapshots, metrics.jsonl of every job,
# under /data/runs/JOB): the learner writes it, the policy server and the
# evaluator read it (`run:NAME` sources). ReadWriteOnce: the three pods
# share it on the learner's node (their podAffinity); with a
# ReadWriteMany storage class, say ReadWriteMany here and drop the
# affinity. Not in ../kustomization.yaml, so `kubectl delete -k deploy/k8s`
# keeps it.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: nudge-store
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 5Gi
---
# Victim (and attacker) checkpoints trained elsewhere, for adversary and
# defence jobs: `victim = "/victims/NAME.safetensors"` in the job file.
# Mounted read-only by the learner, the policy server and the evaluator
# (`path:/victims/...` sources); filled as the README says.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: nudge-victims
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 1Gi
