# Recording and alerting rules for nudge (the compose cluster's Prometheus
# loads them; a Prometheus Operator takes them as a PrometheusRule's spec).
# Checked by `promtool check rules` and unit-tested by `promtool test
# rules rules_test.yml` (check.sh; CI runs it). Every metric named here is
# one nudge exports (tests/observability.rs checks).
groups:
  - name: nudge.recording
    rules:
      # Environment steps per second the learner takes, summed over learners.
      - record: nudge:env_steps:rate1m
        expr: sum by (job) (rate(nudge_env_steps_total[1m]))
      # Share of fragments that came too late to use: stale over stale
      # plus taken (each taken fragment is one policy-lag observation).
      - record: nudge:stale_fragments:share5m
        expr: |
          sum by (job) (rate(nudge_stale_fragments_total[5m]))
            / (sum by (job) (rate(nudge_stale_fragments_total[5m])) + sum by (job) (rate(nudge_policy_lag_count[5m])) > 0)
      # Act latency, 99th percentile over 5 minutes.
      - record: nudge:act_seconds:p99_5m
        expr: histogram_quantile(0.99, sum by (job, le) (rate(nudge_act_seconds_bucket[5m])))
      # The job's progress, 0 to 1.
      - record: nudge:job_progress:ratio
        expr: max by (job) (nudge_job_env_steps) / max by (job) (nudge_job_target_env_steps > 0)
  - name: nudge.alerts
    rules:
      - alert: NudgeTargetDown
        expr: up{job=~"learner|policy-server|evaluator|actor"} == 0
        for: 1m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.job }} at {{ $labels.instance }} does not answer scrapes"
      - alert: NudgeLearnerNotAdvancing
        # Live actors, steps left to do, and no new version for 5 minutes.
        expr: |
          max by (job, instance) (changes(nudge_learner_version{slot="trained"}[5m])) == 0
            and on (job, instance) max by (job, instance) (nudge_actors{state="live"}) > 0
            and on (job, instance) max by (job, instance) (nudge_job_env_steps) < max by (job, instance) (nudge_job_target_env_steps)
        for: 5m
        labels:
          severity: critical
        annotations:
          summary: "the learner at {{ $labels.instance }} has live actors and made no version for 10 minutes"
      - alert: NudgeStoreFailing
        expr: max by (job, instance, slot) (nudge_store_failing) == 1
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "the {{ $labels.slot }} slot's store refuses writes (nudge status says why)"
      - alert: NudgeActorsExpired
        expr: max by (job, instance) (nudge_actors{state="expired"}) > 0
        for: 2m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} actors of {{ $labels.instance }} have not been heard from for a lease"
      - alert: NudgeFragmentsRefused
        # More than one refused fragment a second, for 5 minutes.
        expr: sum by (job, instance) (rate(nudge_fragments_refused_total[5m])) > 1
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "the learner at {{ $labels.instance }} refuses {{ $value | humanize }} fragments/s"
      - alert: NudgeEvaluatorSaturated
        # Every evaluation place busy for 10 minutes (new requests wait
        # or are refused).
        expr: max by (job, instance) (nudge_evaluations_running) >= max by (job, instance) (nudge_evaluations_capacity)
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "the evaluator at {{ $labels.instance }} is saturated"
