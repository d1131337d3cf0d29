"""The crate docs' snippet, as a script: the mean action of a nudge
checkpoint for observations given as JSON rows on stdin; prints JSON rows.

    python3 mean_action.py checkpoint.safetensors < observations.json
"""
import json
import sys

import numpy as np
from safetensors.numpy import load_file

t = load_file(sys.argv[1])
n = len([k for k in t if k.startswith("policy.") and k.endswith(".weight")])
out = []
for obs in json.load(sys.stdin):
    x = np.clip((np.asarray(obs, dtype=np.float64) - t["obs_norm.mean"]) / np.sqrt(t["obs_norm.var"] + 0.01), -5, 5)
    for l in range(n):
        x = t[f"policy.{l}.weight"] @ x + t[f"policy.{l}.bias"]
        x = np.tanh(x) if l < n - 1 else x
    out.append([float(v) for v in x])
print(json.dumps(out))
