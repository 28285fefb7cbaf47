#!/usr/bin/env bash
# The main job. Until the autonomous load (planner, control, perception) lands, it sets up, starts
# the simulator headless (physics, lasers, stereo) and prints what it publishes over 5 s of sim
# time; then it ends every process it started.
#   scripts/run_demo.sh [--duration S]
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
duration=5
[ "${1:-}" = "--duration" ] && duration="$2"
bash "$HERE/setup.sh"
source "$HERE/env.sh"
"$HERE/start_sim.sh" > "${TMPDIR:-/tmp}/excavator_sim_$$.log" 2>&1 &
sim=$!
trap 'kill -TERM $sim 2>/dev/null; wait $sim 2>/dev/null' EXIT INT TERM
echo "[demo] simulator started (log: ${TMPDIR:-/tmp}/excavator_sim_$$.log); listening ${duration} s of sim time"
"$HERE/../ros2_ws/install/excavator_sim/lib/excavator_sim/topic_monitor" --duration "$duration"
