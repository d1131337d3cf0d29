#!/usr/bin/env bash
# Checks the Prometheus files offline with promtool (Debian's `prometheus`
# package has it): the rules parse, their unit tests pass, the compose
# Prometheus's configuration parses. CI runs it (.ci/run).
#
#   deploy/observability/check.sh
set -euo pipefail
cd "$(dirname "$0")"
case "${1:-}" in
  -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
esac
command -v promtool >/dev/null || {
  echo "check.sh: promtool is not installed (apt-get install prometheus)" >&2
  exit 1
}
promtool check rules rules.yml
promtool test rules rules_test.yml
promtool check config prometheus.yml
