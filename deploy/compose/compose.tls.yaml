# TLS and a bearer token for the compose cluster, as an overlay:
#
#   nudge certs --out deploy/compose/certs   # a development CA, certificates, a token
#   chmod 0644 deploy/compose/certs/*        # development only: see README.md
#   docker-compose -f deploy/compose/compose.yaml -f deploy/compose/compose.tls.yaml up -d
#
# Every server speaks TLS with its own certificate (its service name and
# 127.0.0.1 are in it) and requires the token; clients trust ca.pem and
# send the token. Health stays open (probes carry no token). The files are
# compose secrets, mounted under /run/secrets/.

services:
  learner:
    command:
      - learner
      - --config
      - /jobs/${NUDGE_JOB:-nominal}.toml
      - --listen
      - 0.0.0.0:50051
      - --metrics-listen
      - 0.0.0.0:9090
      - --resume
      - --quiet
      - --actor-lease
      - "${NUDGE_ACTOR_LEASE:-30}"
      - --tls-cert
      - /run/secrets/learner-cert
      - --tls-key
      - /run/secrets/learner-key
      - --token-file
      - /run/secrets/token
    secrets: [ca, learner-cert, learner-key, token]
    healthcheck:
      test: ["CMD", "/nudge", "health", "--server", "https://127.0.0.1:50051", "--tls-ca", "/run/secrets/ca"]

  policy-server:
    command:
      - policy-server
      - --follow-learner
      - https://learner:50051
      - --tls-ca
      - /run/secrets/ca
      - --listen
      - 0.0.0.0:50052
      - --metrics-listen
      - 0.0.0.0:9090
      - --tls-cert
      - /run/secrets/policy-server-cert
      - --tls-key
      - /run/secrets/policy-server-key
      - --token-file
      - /run/secrets/token
    secrets: [ca, policy-server-cert, policy-server-key, token]
    healthcheck:
      test: ["CMD", "/nudge", "health", "--server", "https://127.0.0.1:50052", "--tls-ca", "/run/secrets/ca"]

  actor:
    command:
      - actor
      - --learner
      - https://learner:50051
      - --policy-server
      - https://policy-server:50052
      - --envs
      - "${NUDGE_ENVS:-4}"
      - --metrics-listen
      - 0.0.0.0:9090
      - --tls-ca
      - /run/secrets/ca
      - --token-file
      - /run/secrets/token
    secrets: [ca, token]

  evaluator:
    command:
      - evaluator
      - --listen
      - 0.0.0.0:50053
      - --runs
      - /data/runs
      - --metrics-listen
      - 0.0.0.0:9090
      - --tls-cert
      - /run/secrets/evaluator-cert
      - --tls-key
      - /run/secrets/evaluator-key
      - --token-file
      - /run/secrets/token
    secrets: [ca, evaluator-cert, evaluator-key, token]
    healthcheck:
      test: ["CMD", "/nudge", "health", "--server", "https://127.0.0.1:50053", "--tls-ca", "/run/secrets/ca"]

secrets:
  ca:
    file: ${NUDGE_CERTS:-./certs}/ca.pem
  token:
    file: ${NUDGE_CERTS:-./certs}/token
  learner-cert:
    file: ${NUDGE_CERTS:-./certs}/learner.pem
  learner-key:
    file: ${NUDGE_CERTS:-./certs}/learner.key
  policy-server-cert:
    file: ${NUDGE_CERTS:-./certs}/policy-server.pem
  policy-server-key:
    file: ${NUDGE_CERTS:-./certs}/policy-server.key
  evaluator-cert:
    file: ${NUDGE_CERTS:-./certs}/evaluator.pem
  evaluator-key:
    file: ${NUDGE_CERTS:-./certs}/evaluator.key
