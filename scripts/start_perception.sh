#!/usr/bin/env bash
# Start the truck pose estimator (node truck_pose_estimator). Foreground until Ctrl-C or SIGTERM.
#   scripts/start_perception.sh [--no-stereo] [--no-lasers] [-p NAME:=VALUE ...]
#     --no-stereo     lasers only          --no-lasers     stereo only
#     -p NAME:=VALUE  a parameter (see ros2_ws/src/excavator_perception/config/perception.yaml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
NODE_HELP_LINES=5
source "$HERE/lib/node.sh"
node_option() {
  case "$1" in
    --no-stereo) NODE_ARGS+=(-p use_stereo:=false); NODE_SHIFT=1 ;;
    --no-lasers) NODE_ARGS+=(-p use_lasers:=false); NODE_SHIFT=1 ;;
  esac
}
node_args "$@"
# One thread per OpenMP pool (open3d): the node's own threads share the cores with the sim.
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
node_exec excavator_perception estimator_node perception.yaml
