#!/usr/bin/env bash
# Start the markers of what the autonomy sees and does (node autonomy_markers): the perceived
# truck and bed, the dump goal, the planned and executed pivot paths, on /visualization/markers.
# Foreground until Ctrl-C or SIGTERM.
#   scripts/start_markers.sh [-p NAME:=VALUE ...]
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
NODE_HELP_LINES=5
source "$HERE/lib/node.sh"
node_args "$@"
node_exec excavator_viz markers_node markers.yaml
