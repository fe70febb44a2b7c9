#!/usr/bin/env bash
# Create .venv (if missing) and install proxemo-sim with its test tools. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
# torch first: the CPU wheel. Asking for it later, through stable-baselines3, pulls a CUDA build.
.venv/bin/python -m pip install -q --disable-pip-version-check "torch==2.13.0" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -m pip install -q --disable-pip-version-check -e ".[dev]" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "import proxemo_sim, mujoco, torch; print('proxemo_sim', proxemo_sim.__version__, '| mujoco', mujoco.__version__, '| torch', torch.__version__)"
