#!/usr/bin/env bash
# Start control: the trajectory follower (IK validation of each plan) and the joint controller
# (feed-forward + PID at the joint-state rate), two nodes in one process. Runs in the foreground
# until Ctrl-C or SIGTERM, then ends its nodes cleanly.
#
#   scripts/start_control.sh [-p NAME:=VALUE ...] [-r FROM:=TO ...]
#     -p NODE:NAME:=VALUE  a parameter of node joint_controller or trajectory_follower (see
#                     ros2_ws/src/excavator_control/config/control.yaml), e.g.
#                     -p joint_controller:payload_kg:=0.0 (a bare NAME:=VALUE does not override
#                     the config file, which names the nodes)
#     -r FROM:=TO     a remapping, e.g. -r joint_states:=/relay/joint_states
# The emergency stop: ros2_ws/install/excavator_control/lib/excavator_control/estop on|off
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
ros_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -p|-r)
      [ $# -ge 2 ] || { echo "start_control.sh: $1 needs a value (see --help)" >&2; exit 2; }
      ros_args+=("$1" "$2"); shift ;;
    -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
    *) echo "start_control.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PKG="$(cd "$HERE/../ros2_ws/install/excavator_control" && pwd)"
CONFIG="$PKG/share/excavator_control/config/control.yaml"
procs_start control "$PKG/lib/excavator_control/control_node" --ros-args --params-file "$CONFIG" \
  ${ros_args[@]+"${ros_args[@]}"}
procs_wait
