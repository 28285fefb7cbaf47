#!/usr/bin/env bash
# Start the DMP library and planner (node dmp_planner). Foreground until Ctrl-C or SIGTERM.
#   scripts/start_planner.sh [--library DIR] [-p NAME:=VALUE ...]
#     --library DIR   the library directory (default: <repo>/library)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --library) args+=(-p "library_dir:=$(realpath -m "$2")"); shift ;;
    -p) args+=(-p "$2"); shift ;;
    -h|--help) sed -n '2,4p' "$0"; exit 0 ;;
    *) echo "start_planner.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PKG="$HERE/../ros2_ws/install/excavator_dmp_planner"
exec "$PKG/lib/excavator_dmp_planner/planner_node" --ros-args \
  --params-file "$PKG/share/excavator_dmp_planner/config/planner.yaml" ${args[@]+"${args[@]}"}
