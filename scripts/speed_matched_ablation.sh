#!/usr/bin/env bash
# Emotion accuracy with speed matched across emotions, and with one cue at a time made neutral
# (docs/gaits.md, "Posture over speed"). About 6 minutes on one core of the development machine.
#
#   bash scripts/speed_matched_ablation.sh          results in $OUT (default runs/speed), one JSON per cell
set -euo pipefail
cd "$(dirname "$0")/.."
PS=${PROXEMO_SIM:-.venv/bin/proxemo-sim}
OUT=${OUT:-runs/speed}
MODELS=${MODELS:-fast lstm fast_v1 lstm_v1}
gen=(--per-emotion 40 --seed 55123 --frames 100 --overwrite)
evaluate() {  # model, data folder, result name
  "$PS" eval-proxemo --model "$1" --data "$2" --split all --max-samples 1000 --seed 0 --json "$OUT/$3_$1.json" \
    --no-progress
}
mkdir -p "$OUT"
"$PS" gaits make "${gen[@]}" --out "$OUT/ordinary" > /dev/null
"$PS" gaits make "${gen[@]}" --speed-matched --out "$OUT/matched" > /dev/null
for m in $MODELS; do
  evaluate "$m" "$OUT/ordinary" ordinary
  evaluate "$m" "$OUT/matched" matched
done
for cues in walk_ratio arm_swing elbow_flexion trunk_pitch head_pitch jitter stomp "trunk_pitch head_pitch" \
            "walk_ratio arm_swing elbow_flexion trunk_pitch head_pitch jitter stomp"; do
  name=$(echo "$cues" | tr ' ' '+')
  [ ${#name} -gt 40 ] && name=every_cue
  # shellcheck disable=SC2086  # the cues are separate words
  "$PS" gaits make "${gen[@]}" --speed-matched --neutral-cues $cues --out "$OUT/neutral_$name" > /dev/null
  for m in lstm fast; do
    evaluate "$m" "$OUT/neutral_$name" "neutral_$name"
  done
done
