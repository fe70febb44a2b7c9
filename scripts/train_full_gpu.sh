#!/usr/bin/env bash
# Train the full ProxEmo network on one GPU for a fixed budget, starting from the shipped weights, and write
# weights, config.json and MODEL_CARD.md (docs/proxemo.md, "The full network on a CPU").
#
#   bash scripts/train_full_gpu.sh [MINUTES]          default 10 minutes of training
#
# Settings (environment): NAME, the shipped weights to start from (default full_relative; policies/proxemo/NAME);
# OUT (default runs/gpu/NAME); DATA, a gaits folder (default runs/reproduce/gaits_300, made here with
# `gaits make` when absent; PER_EMOTION gaits per emotion, default 300); LOOP, windows of the robot's camera
# mixed into each batch when the file exists (default runs/reproduce/loop_train.npz); BATCH (default 64);
# LR (default 0.001); DEVICE (default auto: the GPU torch sees, else the CPU, so the script also runs, slowly,
# where there is none); EVAL_SAMPLES (default 1000 test views). Running it again continues the run in OUT.
# The start is the shipped weights, not their optimiser state (a fresh Adam). To ship the result, copy OUT to
# policies/proxemo/NAME.
set -euo pipefail
cd "$(dirname "$0")/.."
PS=${PROXEMO_SIM:-.venv/bin/proxemo-sim}
PY=${PYTHON:-.venv/bin/python}
MINUTES=${1:-10}
NAME=${NAME:-full_relative}
INIT=policies/proxemo/$NAME
OUT=${OUT:-runs/gpu/$NAME}
DATA=${DATA:-runs/reproduce/gaits_300}
LOOP=${LOOP:-runs/reproduce/loop_train.npz}
BATCH=${BATCH:-64}
[ -f "$INIT/config.json" ] || { echo "train_full_gpu.sh: no shipped weights in $INIT" >&2; exit 2; }
input=$("$PY" -c 'import json, sys; print(json.load(open(sys.argv[1]))["input"])' "$INIT/config.json")

[ -f "$DATA/features.h5" ] || "$PS" gaits make --per-emotion "${PER_EMOTION:-300}" --seed 7 --frames 100 --out "$DATA"
resume=(); [ -f "$OUT/checkpoint.json" ] && resume=(--resume)
loop=(); [ -f "$LOOP" ] && loop=(--loop-data "$LOOP" --loop-share 0.5)
"$PS" train-proxemo --model full --input "$input" --init-from "$INIT" --device "${DEVICE:-auto}" \
  --data "$DATA" --out "$OUT" --batch-size "$BATCH" --lr "${LR:-0.001}" --decay-every 1000 \
  --samples-per-epoch $((BATCH * 100)) --epochs 100000 --time-limit-min "$MINUTES" --camera-augment \
  --threads "$(nproc)" --no-progress "${loop[@]}" "${resume[@]}"
"$PS" eval-proxemo --model "$OUT" --data "$DATA" --max-samples "${EVAL_SAMPLES:-1000}" --seed 0 \
  --threads "$(nproc)" --json "$OUT/eval_offline.json" --no-progress
"$PY" - "$OUT" "$NAME" <<'PYEOF'
import sys
from proxemo_sim.proxemo.model_card import write_card
out, name = sys.argv[1], sys.argv[2]
card = write_card(out, name, [("Held-out gaits of the training data (unseen gaits, angles and distances)",
                               f"{out}/eval_offline.json")], None, "bash scripts/train_full_gpu.sh",
                  notes=f"Continued from the shipped `{name}` weights by scripts/train_full_gpu.sh. Not yet "
                        "checked in the loop (proxemo-sim eval-perception) or on real walks.")
print("wrote", card)
PYEOF
