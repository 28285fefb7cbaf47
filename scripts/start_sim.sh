#!/usr/bin/env bash
# Start the simulator as separate processes: physics with the lasers (mujoco_sim and
# mujoco_lasers, one process: the lasers cast rays in the physics state) and the stereo camera
# (mujoco_stereo). Runs in the foreground until Ctrl-C or SIGTERM.
#
#   scripts/start_sim.sh [--no-stereo] [--no-lasers] [--fast] [-p NAME:=VALUE ...]
#     --fast          as fast as the machine can (real_time_factor 0); sim time stays exact. A
#                     site asleep at rest (braked, still) runs hundreds of times real time, its
#                     /clock and joint states at 100 Hz of sim time: bound it with
#                     -p real_time_factor:=N where subscribers must keep up
#     -p NAME:=VALUE  a parameter of mujoco_sim (see ros2_ws/src/excavator_sim/config/sim.yaml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
stereo=1; sim_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --no-stereo) stereo=0 ;;
    --no-lasers) sim_args+=(-p enable_lasers:=false) ;;
    --fast) sim_args+=(-p real_time_factor:=0.0) ;;
    -p) sim_args+=(-p "$2"); shift ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "start_sim.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PKG="$(cd "$HERE/../ros2_ws/install/excavator_sim" && pwd)"
CONFIG="$PKG/share/excavator_sim/config/sim.yaml"
procs_start physics "$PKG/lib/excavator_sim/sim_node" --ros-args --params-file "$CONFIG" \
  ${sim_args[@]+"${sim_args[@]}"}
if [ "$stereo" = 1 ]; then
  procs_start stereo "$PKG/lib/excavator_sim/stereo_node" --ros-args --params-file "$CONFIG"
fi
procs_wait
