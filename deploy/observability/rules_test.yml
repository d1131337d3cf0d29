# Unit tests of rules.yml: `promtool test rules rules_test.yml` (check.sh).
# Series carry the labels a scrape of the compose cluster gives them (job,
# instance from Prometheus; role from nudge).
rule_files:
  - rules.yml
evaluation_interval: 1m
tests:
  # A learner with live actors and steps to do, stuck at version 3.
  - interval: 1m
    input_series:
      - series: 'nudge_learner_version{job="learner",instance="learner:9090",role="learner",slot="trained"}'
        values: "3x20"
      - series: 'nudge_actors{job="learner",instance="learner:9090",role="learner",state="live"}'
        values: "2x20"
      - series: 'nudge_job_env_steps{job="learner",instance="learner:9090",role="learner"}'
        values: "100x20"
      - series: 'nudge_job_target_env_steps{job="learner",instance="learner:9090",role="learner"}'
        values: "1000x20"
    alert_rule_test:
      - eval_time: 3m
        alertname: NudgeLearnerNotAdvancing
        exp_alerts: []
      - eval_time: 12m
        alertname: NudgeLearnerNotAdvancing
        exp_alerts:
          - exp_labels:
              severity: critical
              job: learner
              instance: learner:9090
            exp_annotations:
              summary: "the learner at learner:9090 has live actors and made no version for 10 minutes"
    promql_expr_test:
      - expr: nudge:job_progress:ratio
        eval_time: 5m
        exp_samples:
          - labels: 'nudge:job_progress:ratio{job="learner"}'
            value: 0.1
  # The same learner advancing, and one whose job is done: no alert.
  - interval: 1m
    input_series:
      - series: 'nudge_learner_version{job="learner",instance="a:9090",role="learner",slot="trained"}'
        values: "0+1x20"
      - series: 'nudge_actors{job="learner",instance="a:9090",role="learner",state="live"}'
        values: "2x20"
      - series: 'nudge_job_env_steps{job="learner",instance="a:9090",role="learner"}'
        values: "100+10x20"
      - series: 'nudge_job_target_env_steps{job="learner",instance="a:9090",role="learner"}'
        values: "1000x20"
      - series: 'nudge_learner_version{job="learner",instance="b:9090",role="learner",slot="trained"}'
        values: "9x20"
      - series: 'nudge_actors{job="learner",instance="b:9090",role="learner",state="live"}'
        values: "2x20"
      - series: 'nudge_job_env_steps{job="learner",instance="b:9090",role="learner"}'
        values: "1000x20"
      - series: 'nudge_job_target_env_steps{job="learner",instance="b:9090",role="learner"}'
        values: "1000x20"
    alert_rule_test:
      - eval_time: 15m
        alertname: NudgeLearnerNotAdvancing
        exp_alerts: []
  # A store that refuses writes from minute 5, actors expired from minute 3,
  # refusals at 10 fragments/s, an evaluator at capacity, a dead target;
  # 1000 env steps/s recorded.
  - interval: 1m
    input_series:
      - series: 'nudge_store_failing{job="learner",instance="learner:9090",role="learner",slot="trained"}'
        values: "0x4 1x15"
      - series: 'nudge_actors{job="learner",instance="learner:9090",role="learner",state="expired"}'
        values: "0x2 1x17"
      - series: 'nudge_fragments_refused_total{job="learner",instance="learner:9090",role="learner",code="invalid_argument"}'
        values: "0+600x20"
      - series: 'nudge_env_steps_total{job="learner",instance="learner:9090",role="learner"}'
        values: "0+60000x20"
      - series: 'nudge_evaluations_running{job="evaluator",instance="evaluator:9090",role="evaluator"}'
        values: "2x20"
      - series: 'nudge_evaluations_capacity{job="evaluator",instance="evaluator:9090",role="evaluator"}'
        values: "2x20"
      - series: 'up{job="actor",instance="172.18.0.5:9090"}'
        values: "1 1 0x18"
    alert_rule_test:
      - eval_time: 4m
        alertname: NudgeStoreFailing
        exp_alerts: []
      - eval_time: 7m
        alertname: NudgeStoreFailing
        exp_alerts:
          - exp_labels:
              severity: critical
              job: learner
              instance: learner:9090
              slot: trained
            exp_annotations:
              summary: "the trained slot's store refuses writes (nudge status says why)"
      - eval_time: 6m
        alertname: NudgeActorsExpired
        exp_alerts:
          - exp_labels:
              severity: warning
              job: learner
              instance: learner:9090
            exp_annotations:
              summary: "1 actors of learner:9090 have not been heard from for a lease"
      - eval_time: 15m
        alertname: NudgeFragmentsRefused
        exp_alerts:
          - exp_labels:
              severity: warning
              job: learner
              instance: learner:9090
            exp_annotations:
              summary: "the learner at learner:9090 refuses 10 fragments/s"
      - eval_time: 15m
        alertname: NudgeEvaluatorSaturated
        exp_alerts:
          - exp_labels:
              severity: warning
              job: evaluator
              instance: evaluator:9090
            exp_annotations:
              summary: "the evaluator at evaluator:9090 is saturated"
      - eval_time: 5m
        alertname: NudgeTargetDown
        exp_alerts:
          - exp_labels:
              severity: warning
              job: actor
              instance: 172.18.0.5:9090
            exp_annotations:
              summary: "actor at 172.18.0.5:9090 does not answer scrapes"
    promql_expr_test:
      - expr: nudge:env_steps:rate1m
        eval_time: 10m
        exp_samples:
          - labels: 'nudge:env_steps:rate1m{job="learner"}'
            value: 1000
