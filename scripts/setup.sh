#!/usr/bin/env bash
# Create .venv (if missing) and install proxemo-sim with its test tools. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
pip_install() {
  # This machine's pip configuration lists local indexes that may be absent: drop those warnings only.
  .venv/bin/python -m pip install -q --disable-pip-version-check "$@" 2>&1 | { grep -v "^WARNING: Location" || true; }
  return "${PIPESTATUS[0]}"
}
# torch first: the CPU wheel. Asking for it later, through stable-baselines3, pulls a CUDA build.
pip_install "torch==2.13.0"
pip_install -e ".[dev]"
.venv/bin/python -c "import proxemo_sim, mujoco, torch; print('proxemo_sim', proxemo_sim.__version__, '| mujoco', mujoco.__version__, '| torch', torch.__version__)"
