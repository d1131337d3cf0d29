# The job the learner runs (and `nudge train` in job-train.yaml). The store
# is the learner's volume (/data).
apiVersion: v1
kind: ConfigMap
metadata:
  name: nudge-job
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
data:
  job.toml: |
    job_id = "nominal"
    kind = "nominal"
    robot = "point"
    seed = 0
    steps = 5000000
    max_policy_lag = 1
    # Threads of each PPO update: 1, the learner pod requests one core and
    # its actors (lag 1) keep stepping while it updates.
    learner_threads = 1
    store = "/data/runs/nominal"
    actors = 4
    envs = 8
    snapshot_every = 10
