#!/usr/bin/env bash
# Start the task planner (node load_truck): the action /excavator/load_truck
# (excavator_interfaces/action/LoadTruck) loads the truck pass by pass through perception's dump
# goal, plan_load and control, with feedback per phase and pass; canceling stops the arm
# (control/stop) and the brakes hold. Foreground until Ctrl-C or SIGTERM.
#   scripts/start_task.sh [-p NAME:=VALUE ...]   (parameters: ros2_ws/src/excavator_task/config/
#                                                 load_truck.yaml, e.g. -p dump_dwell:=1.5)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -p) [ $# -ge 2 ] || { echo "start_task.sh: -p needs a value (see --help)" >&2; exit 2; }
        args+=(-p "$2"); shift ;;
    -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
    *) echo "start_task.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PKG="$HERE/../ros2_ws/install/excavator_task"
exec "$PKG/lib/excavator_task/load_truck" --ros-args \
  --params-file "$PKG/share/excavator_task/config/load_truck.yaml" ${args[@]+"${args[@]}"}
