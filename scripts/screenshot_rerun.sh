#!/usr/bin/env bash
# Screenshot the native rerun viewer on a recording, as a user would see it (docs/NOTES.md, "Looking at it").
#
#   bash scripts/screenshot_rerun.sh RECORDING.rrd OUT.png [WIDTHxHEIGHT]
#
# Needs Debian's xvfb and mesa-vulkan-drivers (apt-get install xvfb xauth mesa-vulkan-drivers): the viewer
# runs in a virtual X display with Mesa's software Vulkan and quits once the screenshot is written.
set -euo pipefail
cd "$(dirname "$0")/.."
rrd=${1:?usage: screenshot_rerun.sh RECORDING.rrd OUT.png [WIDTHxHEIGHT]}
out=${2:?usage: screenshot_rerun.sh RECORDING.rrd OUT.png [WIDTHxHEIGHT]}
size=${3:-1600x900}
[ -f "$rrd" ] || { echo "screenshot_rerun.sh: no recording at $rrd" >&2; exit 2; }
command -v xvfb-run >/dev/null || { echo "screenshot_rerun.sh: xvfb-run not found; apt-get install xvfb xauth mesa-vulkan-drivers" >&2; exit 2; }
mkdir -p "$(dirname "$out")"
RERUN_ANALYTICS=0 timeout 180 xvfb-run -a -s "-screen 0 ${size}x24" .venv/bin/rerun "$rrd" --window-size "$size" \
  --screenshot-to "$out"
echo "wrote $out"
