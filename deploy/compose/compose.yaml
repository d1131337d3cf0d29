# nudge as a local cluster: the learner, a policy server, scalable actors
# and the evaluator, each in its own container on one private network,
# all from the image deploy/image/build.sh makes (nothing is pulled).
#
#   docker-compose -f deploy/compose/compose.yaml up -d --scale actor=4
#
# Works with docker-compose v1 and `docker compose` v2 (no container_name,
# no deploy.replicas: scale with --scale). Settings come from the
# environment (or an .env file beside this one):
#   NUDGE_IMAGE   image                          [nudge:latest]
#   NUDGE_JOB     job file in jobs/, no .toml    [nominal]
#   NUDGE_ENVS    env copies per actor           [4]
#   NUDGE_BIND    host address of the ports      [127.0.0.1]
#   NUDGE_ACTOR_LEASE  seconds an actor may go unheard [30]
#   NUDGE_*_PORT  host ports (see `ports:` below)
#   NUDGE_PROMETHEUS_IMAGE  Prometheus's image (profile observability)
#                           [nudge-prometheus:latest]
# The TLS and token variant is compose.tls.yaml, an overlay of this file.

x-nudge: &nudge
  image: ${NUDGE_IMAGE:-nudge:latest}
  # SIGTERM first: servers finish open calls, actors exit 0.
  stop_grace_period: 15s
  environment:
    # The services log at INFO by default: job loaded, resumed, progress
    # every 10 s, actors joining and expiring, the job's end, evaluations.
    RUST_LOG: ${RUST_LOG:-info}

services:
  learner:
    <<: *nudge
    # Always --resume: a restarted or recreated learner continues from the
    # newest checkpoint on the volume (a fresh store starts at version 0).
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
      # Plaintext on the cluster's private network (compose.tls.yaml adds
      # TLS and a token): said explicitly, a server refuses it otherwise.
      - --insecure
    volumes:
      - ./jobs:/jobs:ro
      - store:/data
      # Victims and attackers trained elsewhere, for job files to name
      # (/victims/FILE.safetensors).
      - ./victims:/victims:ro
    ports:
      - ${NUDGE_BIND:-127.0.0.1}:${NUDGE_LEARNER_PORT:-50051}:50051
      - ${NUDGE_BIND:-127.0.0.1}:${NUDGE_LEARNER_METRICS_PORT:-9091}:9090
    healthcheck:
      test: ["CMD", "/nudge", "health", "--server", "http://127.0.0.1:50051"]
      interval: 5s
      timeout: 5s
      retries: 3
      start_period: 30s
    restart: unless-stopped

  policy-server:
    <<: *nudge
    # Follows the learner and serves what its job needs: the trained π_nom
    # of a nominal job (swapped in as it trains), the victim of an
    # adversary job, the frozen attacker of a defence job (read by the
    # learner from the file its job names). Asked again whenever the
    # learner comes back, so a learner restarted on another job
    # (NUDGE_JOB=adversary docker-compose up -d) is followed to it.
    command:
      - policy-server
      - --follow-learner
      - http://learner:50051
      - --listen
      - 0.0.0.0:50052
      - --metrics-listen
      - 0.0.0.0:9090
      - --insecure
    ports:
      - ${NUDGE_BIND:-127.0.0.1}:${NUDGE_POLICY_PORT:-50052}:50052
      - ${NUDGE_BIND:-127.0.0.1}:${NUDGE_POLICY_METRICS_PORT:-9092}:9090
    healthcheck:
      test: ["CMD", "/nudge", "health", "--server", "http://127.0.0.1:50052"]
      interval: 5s
      timeout: 5s
      retries: 3
      start_period: 30s
    restart: unless-stopped

  actor:
    <<: *nudge
    # Scalable. Each container's id is its host name and PID (distinct for
    # every replica); the learner assigns each id its own seed. Actors exit
    # 0 when the job is finished, so they restart only after a failure.
    command:
      - actor
      - --learner
      - http://learner:50051
      - --policy-server
      - http://policy-server:50052
      - --envs
      - "${NUDGE_ENVS:-4}"
      - --metrics-listen
      - 0.0.0.0:9090
    depends_on:
      - learner
    restart: on-failure

  evaluator:
    <<: *nudge
    # Evaluates the runs on the volume: `nudge eval remote --server
    # http://127.0.0.1:50053 --nominal run:nominal ...` from the host.
    command:
      - evaluator
      - --listen
      - 0.0.0.0:50053
      - --runs
      - /data/runs
      - --metrics-listen
      - 0.0.0.0:9090
      - --insecure
    volumes:
      - store:/data:ro
    ports:
      - ${NUDGE_BIND:-127.0.0.1}:${NUDGE_EVALUATOR_PORT:-50053}:50053
      - ${NUDGE_BIND:-127.0.0.1}:${NUDGE_EVALUATOR_METRICS_PORT:-9093}:9090
    healthcheck:
      test: ["CMD", "/nudge", "health", "--server", "http://127.0.0.1:50053"]
      interval: 5s
      timeout: 5s
      retries: 3
      start_period: 30s
    restart: unless-stopped

  prometheus:
    # Profile `observability` (`docker-compose --profile observability up
    # -d`): Prometheus scraping every role, each actor replica found by
    # DNS, with nudge's alert and recording rules. Its image is built
    # here from Debian's package, nothing pulled:
    # deploy/observability/build.sh.
    image: ${NUDGE_PROMETHEUS_IMAGE:-nudge-prometheus:latest}
    profiles: [observability]
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
      - --storage.tsdb.retention.time=2d
      - --web.listen-address=0.0.0.0:9090
    volumes:
      - ../observability/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - ../observability/rules.yml:/etc/prometheus/rules.yml:ro
      - prometheus:/prometheus
    ports:
      - ${NUDGE_BIND:-127.0.0.1}:${NUDGE_PROMETHEUS_PORT:-9094}:9090
    restart: unless-stopped

volumes:
  # The learner's store: checkpoints, snapshots, metrics.jsonl.
  store:
  # Prometheus's time series (profile observability).
  prometheus:
