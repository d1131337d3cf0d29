#!/usr/bin/env bash
# Makes (once) the Python environment that runs Safety-Gymnasium 1.0.0 on
# MuJoCo 2.3.3 for the scripts in this folder that record MuJoCo's robots
# (record_sensor_traces.py; goal_in_mujoco.py and record_constant_headings.py
# run in it too). Safety-Gymnasium 1.0.0 pins gymnasium 0.28, so it gets a
# venv of its own, by default $HOME/.cache/nudge/venv-sg (override with
# NUDGE_SG_VENV). Idempotent: a venv that already imports everything is
# left as it is. Prints the venv's python path on its last line.
#
#     PY=$(bash sim/tests/data/mujoco_env.sh | tail -n 1)
#     "$PY" sim/tests/data/record_sensor_traces.py > sim/tests/data/mujoco_sensor_traces.json
#
# Two snags of Safety-Gymnasium 1.0.0 on current Pythons, and what is done:
# - its dataclasses give numpy arrays as field defaults, which Python 3.11
#   refuses ("mutable default ... is not allowed"), so the venv is made from
#   a Python <= 3.10 when one is found (NUDGE_SG_PYTHON, python3.10 on PATH,
#   pyenv's 3.10/3.9/3.8); only with none, from python3 with a .pth hook
#   that turns such array defaults into per-instance copies (default_factory);
# - it pins pygame==2.1.0, which has no wheel for Python >= 3.11 and does not
#   build without SDL's headers; pygame serves only its human rendering, so
#   its other pins are installed as it states them, a pygame wheel, then
#   safety-gymnasium itself without its pins. numpy < 2: gymnasium 0.28 uses
#   names numpy 2 removed (np.bool8).
# Packages come from PyPI. Not run by the tests (cargo test does not depend
# on this venv).
set -euo pipefail
VENV="${NUDGE_SG_VENV:-$HOME/.cache/nudge/venv-sg}"
PY="$VENV/bin/python"
check() {
    "$PY" - <<'PY' >/dev/null 2>&1
import importlib.metadata as md
assert md.version("safety-gymnasium") == "1.0.0"
assert md.version("mujoco") == "2.3.3"
assert md.version("gymnasium").startswith("0.28")
import safety_gymnasium, mujoco, numpy, safetensors.numpy
PY
}
if [ -x "$PY" ] && check; then
    echo "$PY"
    exit 0
fi
BASE="${NUDGE_SG_PYTHON:-}"
if [ -z "$BASE" ]; then
    for candidate in python3.10 "$HOME"/.pyenv/versions/3.10.*/bin/python3 python3.9 \
        "$HOME"/.pyenv/versions/3.9.*/bin/python3 python3.8 "$HOME"/.pyenv/versions/3.8.*/bin/python3; do
        if command -v "$candidate" >/dev/null 2>&1 && "$candidate" -c 'import venv, ssl' 2>/dev/null; then
            BASE="$candidate"
            break
        fi
    done
fi
BASE="${BASE:-python3}"
echo "mujoco_env.sh: making $VENV from $BASE ($("$BASE" --version 2>&1))" >&2
mkdir -p "$(dirname "$VENV")"
rm -rf "$VENV"
"$BASE" -m venv "$VENV"
"$PY" -m pip install --quiet --upgrade pip >&2 || true
"$PY" -m pip install "mujoco==2.3.3" "gymnasium==0.28.1" "gymnasium-robotics==1.2.2" \
    "xmltodict>=0.13.0" "pyyaml>=6.0" "imageio>=2.27.0" "numpy<2" safetensors >&2
"$PY" -m pip install --only-binary pygame "pygame>=2.1.0" >&2
"$PY" -m pip install --no-deps "safety-gymnasium==1.0.0" >&2
if ! "$PY" -c 'import sys; sys.exit(sys.version_info >= (3, 11))'; then
    SITE=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
    cat > "$SITE/nudge_sg_dataclasses.py" <<'PY'
"""Python >= 3.11 refuses unhashable dataclass defaults; Safety-Gymnasium
1.0.0 gives numpy arrays as defaults. Each such default becomes a
default_factory that copies it (3.10 shared one array between instances)."""
import dataclasses

_get_field = dataclasses._get_field


def _patched(cls, a_name, a_type, *args, **kwargs):
    default = cls.__dict__.get(a_name, dataclasses.MISSING)
    if type(default).__name__ == "ndarray":
        setattr(cls, a_name, dataclasses.field(default_factory=lambda v=default: v.copy()))
    return _get_field(cls, a_name, a_type, *args, **kwargs)


dataclasses._get_field = _patched
PY
    echo "import nudge_sg_dataclasses" > "$SITE/nudge_sg_dataclasses.pth"
fi
check || { echo "mujoco_env.sh: the venv at $VENV does not import safety_gymnasium 1.0.0 on mujoco 2.3.3" >&2; exit 1; }
echo "$PY"
