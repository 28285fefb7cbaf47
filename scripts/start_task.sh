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
NODE_HELP_LINES=7
source "$HERE/lib/node.sh"
node_args "$@"
node_exec excavator_task load_truck load_truck.yaml
