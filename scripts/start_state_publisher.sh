#!/usr/bin/env bash
# Start the state publisher (node state_publisher): /tf from /joint_states, /tf_static and
# /robot_description from the one MJCF. Foreground until Ctrl-C or SIGTERM.
#   scripts/start_state_publisher.sh [--model MJCF] [-p NAME:=VALUE ...]
#     --model MJCF    the machine's MJCF (default: excavator_description's mjcf/excavator.xml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --model) args+=(-p "model:=$(realpath -m "$2")"); shift ;;
    -p) args+=(-p "$2"); shift ;;
    -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
    *) echo "start_state_publisher.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PKG="$HERE/../ros2_ws/install/excavator_state_publisher"
exec "$PKG/lib/excavator_state_publisher/state_publisher" --ros-args \
  --params-file "$PKG/share/excavator_state_publisher/config/state_publisher.yaml" \
  ${args[@]+"${args[@]}"}
