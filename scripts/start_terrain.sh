#!/usr/bin/env bash
# Start the terrain node: the pile's and the bed's height maps from the boom's stereo pair
# (perception/pile_map, perception/bed_map). Foreground until Ctrl-C or SIGTERM.
#   scripts/start_terrain.sh [-p NAME:=VALUE ...]
#     -p NAME:=VALUE  a parameter (see the terrain section of excavator_perception's perception.yaml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
NODE_HELP_LINES=5
source "$HERE/lib/node.sh"
node_args "$@"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
node_exec excavator_perception terrain_node perception.yaml
