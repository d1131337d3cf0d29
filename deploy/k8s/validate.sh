#!/usr/bin/env bash
# Validates the manifests offline against the Kubernetes schemas
# (kubernetes-validate from PyPI bundles them; strict: unknown fields are
# errors), and checks that kustomization.yaml lists exactly the files here
# (job-train.yaml, the one-pod alternative, aside).
set -euo pipefail
cd "$(dirname "$0")"
if ! command -v kubernetes-validate >/dev/null; then
  echo "validate.sh: kubernetes-validate is not installed (python3 -m pip install kubernetes-validate)" >&2
  exit 1
fi
files=$(ls *.yaml | grep -v '^kustomization.yaml$')
kubernetes-validate --strict --quiet $files
listed=$(sed -n 's/^  - \(.*\.yaml\)$/\1/p' kustomization.yaml | sort)
expected=$(echo "$files" | grep -v '^job-train.yaml$' | sort)
if [ "$listed" != "$expected" ]; then
  echo "validate.sh: kustomization.yaml lists" $listed "but the folder holds" $expected >&2
  exit 1
fi
echo "deploy/k8s: $(echo "$files" | wc -w) files valid (strict), kustomization complete"
