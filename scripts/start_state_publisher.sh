#!/usr/bin/env bash
# Start the state publisher (node state_publisher): /tf from /joint_states, /tf_static and
# /robot_description from the one MJCF. Foreground until Ctrl-C or SIGTERM.
#   scripts/start_state_publisher.sh [--model MJCF] [-p NAME:=VALUE ...]
#     --model MJCF    the machine's MJCF (default: excavator_description's mjcf/excavator.xml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
NODE_HELP_LINES=5
source "$HERE/lib/node.sh"
node_option() {
  case "$1" in
    --model) [ $# -ge 2 ] || return 0
             NODE_ARGS+=(-p "model:=$(realpath -m "$2")"); NODE_SHIFT=2 ;;
  esac
}
node_args "$@"
node_exec excavator_state_publisher state_publisher state_publisher.yaml
