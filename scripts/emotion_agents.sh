#!/usr/bin/env bash
# Does reading emotions help an RL agent? (docs/results/emotion_agents.md) The same PPO recipe on Mixed-v5 with four
# observations, each with several training seeds, then every final agent on every v5 scene:
#
#   bash scripts/emotion_agents.sh [train] [eval]        (default: both; each resumes where it stopped)
#
#   lidar          lidar, goal, velocity (ppo_mixed_v4's observation)
#   pedestrians    + the tracked-pedestrian table, classifier off (positions, velocities, lidar beams)
#   emotions       + the table with the LSTM's emotion and view-group marginals (v5's classifier)
#   true_emotions  + the table with the true emotion and view group, one-hot (privileged)
#
# pedestrians -> emotions is what reading emotions adds; emotions -> true_emotions what the classifier's errors
# cost. Every run: 4 dummy envs in one process, one torch thread, no evaluation during training (the final
# agent is scored, not a best snapshot), checkpoints every 50k steps (a stopped run continues with --resume).
# On the 2-core development machine a perception run takes about 3x a lidar run.
set -euo pipefail
cd "$(dirname "$0")/.."
PS=${PROXEMO_SIM:-.venv/bin/proxemo-sim}
OUT=${OUT:-runs/emotion_agents}
STEPS=${STEPS:-150000}
SEEDS=${SEEDS:-0 1 2}
FEATURES=${FEATURES:-lidar pedestrians emotions true_emotions}
EPISODES=${EPISODES:-20}
ENGINE=${ENGINE:-local}  # ray: the episodes of a pair on every core (proxemo-sim[ray])
stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(train eval)
mkdir -p "$OUT"

train() {
  for seed in $SEEDS; do
    for features in $FEATURES; do
      local run="$OUT/$features-seed$seed"
      if [ -f "$run/agent.json" ]; then continue; fi
      local resume=()
      [ -f "$run/checkpoint.safetensors" ] && resume=(--resume)
      echo "$(date -u +%H:%M:%S) training $run" >&2
      OMP_NUM_THREADS=1 $PS train-rl --env proxemo_sim/Mixed-v5 --features "$features" --timesteps "$STEPS" \
        --n-envs 4 --seed "$seed" --eval-every 0 --out "$run" --no-progress "${resume[@]}"
    done
  done
}

evaluate() {
  local agents=()
  for seed in $SEEDS; do for features in $FEATURES; do agents+=("$OUT/$features-seed$seed"); done; done
  local resume=()
  [ -d "$OUT/report/runs" ] && resume=(--resume)
  $PS report --policies "${agents[@]}" --episodes "$EPISODES" --seed 1000 --out "$OUT/report" --engine "$ENGINE" \
    --no-progress \
    "${resume[@]}"
  .venv/bin/python scripts/emotion_effect.py "$OUT/report" docs/results
}

for stage in "${stages[@]}"; do
  case "$stage" in
    train) train ;;
    eval) evaluate ;;
    *) echo "emotion_agents.sh: unknown stage '$stage' (expected train, eval)" >&2; exit 2 ;;
  esac
done
