# Prometheus for the compose cluster (profile `observability`): every role
# of the cluster, each actor replica found through compose's DNS (the
# service name `actor` resolves to every replica), and the rules beside
# this file. Every role serves its metrics on port 9090 of its container.
global:
  scrape_interval: 5s
  evaluation_interval: 5s
rule_files:
  - rules.yml  # beside this file (/etc/prometheus/ in the container)
scrape_configs:
  - job_name: learner
    static_configs:
      - targets: ["learner:9090"]
  - job_name: policy-server
    static_configs:
      - targets: ["policy-server:9090"]
  - job_name: evaluator
    static_configs:
      - targets: ["evaluator:9090"]
  - job_name: actor
    dns_sd_configs:
      - names: ["actor"]
        type: A
        port: 9090
        refresh_interval: 5s
