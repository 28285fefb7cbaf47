#!/usr/bin/env bash
# Start the DMP library and planner (node dmp_planner). Foreground until Ctrl-C or SIGTERM.
#   scripts/start_planner.sh [--library DIR] [-p NAME:=VALUE ...]
#     --library DIR   the library directory (default: <repo>/library)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
NODE_HELP_LINES=4
source "$HERE/lib/node.sh"
node_option() {
  case "$1" in
    --library) [ $# -ge 2 ] || return 0
               NODE_ARGS+=(-p "library_dir:=$(realpath -m "$2")"); NODE_SHIFT=2 ;;
  esac
}
node_args "$@"
node_exec excavator_dmp_planner planner_node planner.yaml
