#!/usr/bin/env bash
# Create .venv (if missing) and install proxemo-sim with its test tools and the Ray extra. Idempotent.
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
# ray: the optional engine of `proxemo-sim eval --engine ray`, installed here so its tests run (~1 min, ~350 MB).
pip_install -e ".[dev,ray]"
.venv/bin/python -c "import proxemo_sim, mujoco, torch; print('proxemo_sim', proxemo_sim.__version__, '| mujoco', mujoco.__version__, '| torch', torch.__version__)"
