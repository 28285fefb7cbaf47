#!/usr/bin/env bash
# Start the markers of what the autonomy sees and does (node autonomy_markers): the perceived
# truck and bed, the dump goal, the planned and executed pivot paths, on /visualization/markers.
# Foreground until Ctrl-C or SIGTERM.
#   scripts/start_markers.sh [-p NAME:=VALUE ...]
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -p) args+=(-p "$2"); shift ;;
    -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
    *) echo "start_markers.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PKG="$HERE/../ros2_ws/install/excavator_viz"
exec "$PKG/lib/excavator_viz/markers_node" --ros-args \
  --params-file "$PKG/share/excavator_viz/config/markers.yaml" ${args[@]+"${args[@]}"}
