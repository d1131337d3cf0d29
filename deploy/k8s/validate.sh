#!/usr/bin/env bash
# Validates the Kubernetes manifests offline, from a fresh clone, in a few
# seconds. On a copy of this folder without the secret files (secrets/ as
# the repository has it):
#  1. the base (kustomization.yaml) does not render: kustomize names the
#     missing secrets/ input, so nothing placeholder can ever be applied;
#  2. with test files in secrets/, `kubectl kustomize` renders setup/, the
#     base, the base with the adversary component and train/, and every
#     rendered object (and setup/victims-loader.yaml) validates against the Kubernetes schemas
#     (kubernetes-validate from PyPI bundles them; strict: unknown fields,
#     and kinds without a schema, are errors);
#  3. the rendered objects hold together (checks.py): every Secret and the
#     CA come from the secrets/ files only (hashed names, nothing
#     placeholder, no Namespace or volume in the base), every volume a pod
#     mounts exists, the evaluator's runs folder is the learner's store,
#     every role has a NetworkPolicy admitting Prometheus, the learner a
#     PodDisruptionBudget, every flag the containers pass is one nudge's
#     command line defines, and every file here is used by a kustomization;
#  4. monitoring/ (Prometheus Operator CRDs, not in the base) renders and
#     parses as YAML.
# Needs kubectl (with kustomize v5), python3 and kubernetes-validate.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
fail() { echo "validate.sh: $*" >&2; exit 1; }
command -v kubectl >/dev/null ||
  fail "kubectl is not installed (a kubectl >= 1.27, whose kustomize v5 renders the kustomizations: https://kubernetes.io/docs/tasks/tools/)"
command -v kubernetes-validate >/dev/null ||
  fail "kubernetes-validate is not installed (python3 -m pip install kubernetes-validate)"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
k="$tmp/k8s"
out="$tmp/rendered"
mkdir -p "$k" "$out"
# The folder as a fresh clone has it: whatever secrets/ holds here (an
# operator's real keys, maybe) is neither copied nor read.
tar -C "$here" --exclude='./secrets/*' -cf - . | tar -C "$k" -xf -
mkdir -p "$k/secrets"

# 1. No secret files, no rendering.
if kubectl kustomize "$k" >/dev/null 2>"$tmp/err"; then
  fail "the base renders without the files in secrets/: it would apply Secrets nobody made"
fi
grep -q "secrets/" "$tmp/err" || fail "the base does not render, and not for want of secrets/: $(cat "$tmp/err")"

# 2. Test files (the names the secretGenerator reads), then every variant
# rendered and validated strictly.
inputs=$(sed -n 's/^ *- [a-z.-]*=secrets\/\([^ ]*\)$/\1/p' "$k/kustomization.yaml")
[ -n "$inputs" ] || fail "kustomization.yaml's generators read no secrets/ file"
for f in $inputs; do
  printf 'validate.sh test input %s\n' "$f" >"$k/secrets/$f"
done
kubectl kustomize "$k/setup" >"$out/setup.yaml"
kubectl kustomize "$k" >"$out/base.yaml"
kubectl kustomize "$k/train" >"$out/train.yaml"
sed -i 's/^# components:$/components:/; s/^#   - adversary$/  - adversary/' "$k/kustomization.yaml"
grep -q '^  - adversary$' "$k/kustomization.yaml" || fail "kustomization.yaml lost its commented-out adversary component"
kubectl kustomize "$k" >"$out/adversary.yaml"
sed -i 's/^  - adversary$/  - defence/' "$k/kustomization.yaml"
kubectl kustomize "$k" >"$out/defence.yaml"
kubectl kustomize "$k/monitoring" >"$tmp/monitoring.yaml"
cp "$k/setup/victims-loader.yaml" "$out/victims-loader.yaml"
report=$(cd "$out" && kubernetes-validate --strict --quiet setup.yaml base.yaml train.yaml adversary.yaml defence.yaml victims-loader.yaml 2>&1) ||
  fail "$report"
[ -z "$report" ] || fail "$report"

# 3 and 4.
python3 "$here/checks.py" "$out" "$tmp/monitoring.yaml" "$here" "$here/../../src/cli"
echo "deploy/k8s: $(grep -c '^kind:' "$out"/*.yaml | awk -F: '{n += $2} END {print n}') rendered objects valid (strict) in setup, base, adversary, defence, train, victims-loader; no Secret without secrets/ files; monitoring parses"
