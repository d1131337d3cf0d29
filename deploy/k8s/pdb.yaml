# The learner is one pod: a voluntary disruption (a node drain, the
# cluster autoscaler) never evicts it while it is healthy. Drain its node
# by deleting the pod yourself (`kubectl -n nudge delete pod
# nudge-learner-0`; it resumes from its store when it comes back). A
# learner that is not ready may be evicted (AlwaysAllow), so a broken one
# does not block a drain.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: nudge-learner
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  minAvailable: 1
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: nudge-learner
