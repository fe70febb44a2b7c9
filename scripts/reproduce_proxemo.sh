#!/usr/bin/env bash
# Rebuild the shipped classifiers' data, weights and model cards from scratch (docs/proxemo.md).
#
#   bash scripts/reproduce_proxemo.sh [STAGE ...]     stages: data train eval cards (default: all, in order),
#                                                     and full (the full network, root-relative: hours on a CPU)
#
# Everything goes under $OUT (default runs/reproduce); the cards are written into the model folders
# there. To ship, copy runs/reproduce/models/<name> to policies/proxemo/<name>. On the 2-core development
# machine: data ~6 min, train ~20 min (fast) + ~20 min (lstm), eval ~15 min.
# Every step is seeded: the same commands give the same data and, on the same machine and thread count,
# the same weights. The shipped weights stopped on a time limit part-way through their last epoch (their
# config.json says where); these runs stop at the next whole epoch, so figures agree within about a point.
set -euo pipefail
cd "$(dirname "$0")/.."
PS=${PROXEMO_SIM:-.venv/bin/proxemo-sim}
OUT=${OUT:-runs/reproduce}
FAST_EPOCHS=${FAST_EPOCHS:-50}
LSTM_EPOCHS=${LSTM_EPOCHS:-34}
# Training episodes of the robot camera per scenario and robot behaviour, on the v2 scenes the shipped weights
# were trained on (39,881 windows; session 6's 90-episode set gave no gain and was not shipped).
LOOP_EPISODES=${LOOP_EPISODES:-30}
LOOP_VERSION=${LOOP_VERSION:-v2}
stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(data train eval cards)
mkdir -p "$OUT/models" "$OUT/eval"

data() {
  # The synthetic gaits of the cards, and a fresh set from another seed for the offline check.
  $PS gaits make --per-emotion 300 --seed 7 --frames 100 --out "$OUT/gaits_300" --overwrite
  $PS gaits make --per-emotion 40 --seed 55123 --frames 100 --out "$OUT/gaits_fresh" --overwrite
  # Windows of the robot's camera: training seeds from 10000, validation from 50000; evaluation uses 100-129.
  $PS harvest-windows --episodes "$LOOP_EPISODES" --seed 10000 --version "$LOOP_VERSION" --out "$OUT/loop_train.npz" \
    --no-progress
  $PS harvest-windows --episodes 3 --seed 50000 --version "$LOOP_VERSION" --out "$OUT/loop_val.npz" --no-progress
  # 512 of them, for the full network's validation after each of its short epochs (each costs ~0.1 s a window).
  .venv/bin/python - "$OUT" <<'EOF'
import sys
import numpy as np
out = sys.argv[1]
with np.load(f"{out}/loop_val.npz") as d:
    idx = np.sort(np.random.default_rng(0).choice(len(d["emotion"]), 512, replace=False))
    np.savez(f"{out}/loop_val_512.npz", windows=d["windows"][idx], emotion=d["emotion"][idx],
             view_group=d["view_group"][idx])
EOF
}

train() {
  local common=(--data "$OUT/gaits_300" --samples-per-epoch 16000 --camera-augment
                --loop-data "$OUT/loop_train.npz" --loop-val-data "$OUT/loop_val.npz" --no-progress)
  local resume_fast=() resume_lstm=()
  [ -f "$OUT/models/fast/checkpoint.json" ] && resume_fast=(--resume)
  [ -f "$OUT/models/lstm/checkpoint.json" ] && resume_lstm=(--resume)
  $PS train-proxemo --model fast --input root_relative --model-kwargs '{"per_group": 16}' --out "$OUT/models/fast" \
    --lr 0.002 --decay-every 15 --loop-share 0.75 --epochs "$FAST_EPOCHS" "${common[@]}" "${resume_fast[@]}"
  # v5's LSTM reads the mean of every three frames (frame_pool 3): as accurate in the loop as v2's, a third of the cost.
  $PS train-proxemo --model lstm --model-kwargs '{"frame_pool": 3}' --out "$OUT/models/lstm" --lr 0.001 --grad-clip 1 \
    --decay-every 4 --loop-share 0.5 --epochs "$LSTM_EPOCHS" --threads 1 "${common[@]}" "${resume_lstm[@]}"
}

train_full() {
  # The full network on root-relative joints (full_relative), as shipped in session 7: one thread, stopped by
  # its time limit; run the stage again to continue it (--resume), or scripts/train_full_gpu.sh on a GPU.
  local resume=()
  [ -f "$OUT/models/full_relative/checkpoint.json" ] && resume=(--resume)
  $PS train-proxemo --model full --input window_relative --data "$OUT/gaits_300" --samples-per-epoch 1600 \
    --camera-augment --loop-data "$OUT/loop_train.npz" --loop-val-data "$OUT/loop_val_512.npz" --loop-share 0.5 \
    --lr 0.001 --decay-every 1000 --epochs 60 --checkpoint-every 25 --threads 1 --time-limit-min "${FULL_MINUTES:-135}" \
    --out "$OUT/models/full_relative" --no-progress "${resume[@]}"
}

eval_models() {
  for m in fast lstm; do
    $PS eval-proxemo --model "$OUT/models/$m" --data "$OUT/gaits_300" --max-samples 1000 --seed 0 \
      --json "$OUT/eval/${m}_offline.json" --no-progress
    $PS eval-proxemo --model "$OUT/models/$m" --data "$OUT/gaits_fresh" --split all --max-samples 1000 --seed 0 \
      --json "$OUT/eval/${m}_fresh.json" --no-progress
  done
  # The in-loop protocol of docs/proxemo.md (v5): SocialNav, 10 pedestrians, robot standing, 30 episodes, the robot's camera.
  $PS eval-perception --env proxemo_sim/SocialNav-v5 --num-pedestrians 10 --episodes 30 --seed 100 --max-steps 300 \
    --variants camera --classifier "$OUT/models/fast" "$OUT/models/lstm" fast_v1 lstm_v2 \
    --json "$OUT/eval/loop_socialnav10.json" --no-progress
}

cards() {
  .venv/bin/python - "$OUT" <<'EOF'
import glob, sys
from proxemo_sim.proxemo.model_card import real_walks, write_card
out = sys.argv[1]
bvh = sorted(glob.glob("../shared/data/mocap/*.bvh"))  # real neutral walks, where the checkout has them
LIMITS = ("Trained and tested on the project's gait generator and simulator only: its accuracy on real people "
          "walking happily, sadly or angrily is unknown, and the loop windows teach it this simulator's crowd. "
          "The in-loop figures are for one scenario with the robot standing (docs/proxemo.md, "In the loop").")
for name, baseline in (("fast", "fast_v1"), ("lstm", "lstm_v2")):
    card = write_card(f"{out}/models/{name}", name,
                      [("Held-out gaits of the training data (the split's test part, unseen angles and distances)",
                        f"{out}/eval/{name}_offline.json"),
                       ("Fresh gaits (another generator seed, all views)", f"{out}/eval/{name}_fresh.json")],
                      f"{out}/eval/loop_socialnav10.json", "bash scripts/reproduce_proxemo.sh",
                      classifier=f"{out}/models/{name}", baseline=baseline, notes=LIMITS,
                      walks=real_walks(f"{out}/models/{name}", bvh) if bvh else None)
    print("wrote", card)
EOF
}

for stage in "${stages[@]}"; do
  case "$stage" in
    data) data ;;
    train) train ;;
    full) train_full ;;
    eval) eval_models ;;
    cards) cards ;;
    *) echo "reproduce_proxemo.sh: unknown stage '$stage' (expected data, train, full, eval, cards)" >&2; exit 2 ;;
  esac
done
