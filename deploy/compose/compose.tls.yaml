# TLS and a bearer token for the compose cluster, as an overlay:
#
#   nudge certs --out deploy/compose/certs   # a development CA, certificates, a token per role
#   chmod 0644 deploy/compose/certs/*        # development only: see README.md
#   docker-compose -f deploy/compose/compose.yaml -f deploy/compose/compose.tls.yaml up -d
#
# Every server speaks TLS with its own certificate (its service name and
# 127.0.0.1 are in it) and requires a token: the admin's (`token`) or the
# token of a role that may make the call (the roles table in docs/services.md:
# actors send token-actor, the policy server shows the learner
# token-policy-server); clients trust ca.pem. Health stays open (probes carry no token). The files are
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
      - --actor-lease
      - "${NUDGE_ACTOR_LEASE:-30}"
      - --tls-cert
      - /run/secrets/learner-cert
      - --tls-key
      - /run/secrets/learner-key
      - --token-file
      - /run/secrets/token
      - --role-token
      - actor=/run/secrets/token-actor
      - --role-token
      - policy-server=/run/secrets/token-policy-server
      - --role-token
      - observer=/run/secrets/token-observer
    secrets: [ca, learner-cert, learner-key, token, token-actor, token-policy-server, token-observer]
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
      - --role-token
      - actor=/run/secrets/token-actor
      - --role-token
      - evaluation-client=/run/secrets/token-evaluation-client
      - --role-token
      - observer=/run/secrets/token-observer
      - --learner-token-file
      - /run/secrets/token-policy-server
    secrets: [ca, policy-server-cert, policy-server-key, token, token-actor, token-evaluation-client, token-observer, token-policy-server]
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
      - /run/secrets/token-actor
    secrets: [ca, token-actor]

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
      - --role-token
      - evaluation-client=/run/secrets/token-evaluation-client
      - --role-token
      - observer=/run/secrets/token-observer
    secrets: [ca, evaluator-cert, evaluator-key, token, token-evaluation-client, token-observer]
    healthcheck:
      test: ["CMD", "/nudge", "health", "--server", "https://127.0.0.1:50053", "--tls-ca", "/run/secrets/ca"]

secrets:
  ca:
    file: ${NUDGE_CERTS:-./certs}/ca.pem
  token:
    file: ${NUDGE_CERTS:-./certs}/token
  token-actor:
    file: ${NUDGE_CERTS:-./certs}/token-actor
  token-policy-server:
    file: ${NUDGE_CERTS:-./certs}/token-policy-server
  token-evaluation-client:
    file: ${NUDGE_CERTS:-./certs}/token-evaluation-client
  token-observer:
    file: ${NUDGE_CERTS:-./certs}/token-observer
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
