#!/usr/bin/env bash
# End-to-end training throughput of the compose cluster (2 actor
# containers) beside the same job in one process (`nudge bench train`), and
# with the TLS + token overlay; ROUNDS alternating runs of each (default 3),
# medians printed. Needs a Docker daemon; builds the image from this
# checkout.
#
#   deploy/test/bench.sh [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-3}
cargo build --release --bin nudge
nudge=target/release/nudge
tag="nudge:bench-$$"
deploy/image/build.sh --binary "$nudge" --tag "$tag" >/dev/null
work=$(mktemp -d /tmp/nudge-bench.XXXXXX)
project="nudgebench$$"
cleanup() {
  for f in "" tls; do
    docker-compose --ansi never -p "$project$f" -f deploy/compose/compose.yaml \
      ${f:+-f deploy/compose/compose.tls.yaml} down -v --timeout 5 >/dev/null 2>&1 || true
  done
  docker rmi -f "$tag" >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
"$nudge" certs --out "$work/certs" >/dev/null
chmod 0644 "$work/certs"/*
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
export NUDGE_IMAGE="$tag" NUDGE_JOB=bench NUDGE_ENVS=8 NUDGE_CERTS="$work/certs"

# One cluster run: prints the learner's steps/s when the job has finished.
cluster() {
  local name="$1" files=(-f deploy/compose/compose.yaml) flags=() scheme=http
  if [ "$name" = tls ]; then
    files+=(-f deploy/compose/compose.tls.yaml)
    flags=(--tls-ca "$work/certs/ca.pem" --token-file "$work/certs/token")
    scheme=https
  fi
  export NUDGE_LEARNER_PORT=$(free_port) NUDGE_LEARNER_METRICS_PORT=$(free_port) \
    NUDGE_POLICY_PORT=$(free_port) NUDGE_POLICY_METRICS_PORT=$(free_port) \
    NUDGE_EVALUATOR_PORT=$(free_port) NUDGE_EVALUATOR_METRICS_PORT=$(free_port)
  local p="$project${name#plain}"
  docker-compose --ansi never -p "$p" "${files[@]}" up -d --scale actor=0 >/dev/null 2>&1
  until "$nudge" status --learner "$scheme://127.0.0.1:$NUDGE_LEARNER_PORT" "${flags[@]}" >/dev/null 2>&1; do sleep 0.5; done
  docker-compose --ansi never -p "$p" "${files[@]}" up -d --scale actor=2 >/dev/null 2>&1
  local s
  for _ in $(seq 1 600); do
    s=$("$nudge" status --learner "$scheme://127.0.0.1:$NUDGE_LEARNER_PORT" "${flags[@]}" --json 2>/dev/null || true)
    if echo "$s" | python3 -c 'import json,sys; sys.exit(0 if json.load(sys.stdin)["finished"] else 1)' 2>/dev/null; then
      break
    fi
    sleep 0.5
  done
  echo "$s" | python3 -c 'import json,sys; print(round(json.load(sys.stdin)["steps_per_second"]))'
  docker-compose --ansi never -p "$p" "${files[@]}" down -v --timeout 5 >/dev/null 2>&1
}

declare -a one plain tls
for r in $(seq 1 "$rounds"); do
  one+=("$("$nudge" bench train --actors 2 --envs 8 --steps 200000 --max-policy-lag 0 --json 2>/dev/null | tail -1 |
    python3 -c 'import json,sys; print(round(json.load(sys.stdin)["env_steps_per_s"]))')")
  plain+=("$(cluster plain)")
  tls+=("$(cluster tls)")
  echo "round $r: one process ${one[-1]}, compose ${plain[-1]}, compose + TLS + token ${tls[-1]} env steps/s" >&2
done
median() { printf '%s\n' "$@" | sort -n | awk '{ a[NR] = $1 } END { print a[int((NR + 1) / 2)] }'; }
m1=$(median "${one[@]}"); m2=$(median "${plain[@]}"); m3=$(median "${tls[@]}")
echo "nominal, Point, 2 actors × 8 envs, on-policy, 200k steps; medians of $rounds rounds:"
echo "  one process (nudge bench train):     $m1 env steps/s"
echo "  compose, 2 actor containers:         $m2 env steps/s ($(python3 -c "print(f'{$m2/$m1:.2f}')") × one process)"
echo "  compose + TLS + token:               $m3 env steps/s ($(python3 -c "print(f'{$m3/$m2:.2f}')") × plain compose)"
printf '{"bench":"compose","rounds":%s,"one_process":%s,"compose":%s,"compose_tls_token":%s}\n' "$rounds" "$m1" "$m2" "$m3"
