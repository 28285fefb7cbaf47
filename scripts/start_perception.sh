#!/usr/bin/env bash
# Start the truck pose estimator (node truck_pose_estimator). Foreground until Ctrl-C or SIGTERM.
#   scripts/start_perception.sh [--no-stereo] [--no-lasers] [-p NAME:=VALUE ...]
#     --no-stereo     lasers only          --no-lasers     stereo only
#     -p NAME:=VALUE  a parameter (see ros2_ws/src/excavator_perception/config/perception.yaml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --no-stereo) args+=(-p use_stereo:=false) ;;
    --no-lasers) args+=(-p use_lasers:=false) ;;
    -p) args+=(-p "$2"); shift ;;
    -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
    *) echo "start_perception.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
# One thread per OpenMP pool (open3d): the node's own threads share the cores with the sim.
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
PKG="$HERE/../ros2_ws/install/excavator_perception"
exec "$PKG/lib/excavator_perception/estimator_node" --ros-args \
  --params-file "$PKG/share/excavator_perception/config/perception.yaml" ${args[@]+"${args[@]}"}
