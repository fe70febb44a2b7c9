#!/usr/bin/env bash
# Set up, lint, run the whole test suite. This is the command CI runs (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check proxemo_sim tests examples
MUJOCO_GL=${MUJOCO_GL:-egl} .venv/bin/python -m pytest -q "$@"
