#!/usr/bin/env bash
# Serve the running graph's topics over the Foxglove WebSocket protocol (ws://localhost:8765 by
# default): CDR messages with ros2msg schemas, as in a recorded bag. In Foxglove: Open
# connection, Foxglove WebSocket, then Import layout docs/foxglove_layout.json.
# Runs in the foreground until Ctrl-C or SIGTERM.
#
#   scripts/start_foxglove.sh [--port N] [--address A] [--topics REGEX ...] [-p NAME:=VALUE ...]
#     --port N        WebSocket port (default 8765); 0: any free port (the log says which)
#     --address A     address to listen on (default 127.0.0.1; 0.0.0.0: every interface)
#     --topics ...    topics to serve, as regular expressions matched against whole names
#                     (default: every topic)
#     -p NAME:=VALUE  a parameter of foxglove_bridge (see excavator_foxglove/config/foxglove.yaml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in -h|--help) sed -n '2,12p' "$0"; exit 0 ;; esac
source "$HERE/env.sh"
args=(); topics=()
while [ $# -gt 0 ]; do
  case "$1" in
    --port) args+=(-p "port:=${2:?--port needs a number}"); shift ;;
    --address) args+=(-p "address:=${2:?--address needs an address}"); shift ;;
    --topics)
      while [ $# -gt 1 ] && [ "${2#-}" = "$2" ]; do topics+=("'$2'"); shift; done
      if [ "${#topics[@]}" -eq 0 ]; then
        echo 'start_foxglove.sh: --topics needs a topic' >&2; exit 2
      fi ;;
    -p) args+=(-p "${2:?-p needs NAME:=VALUE}"); shift ;;
    *) echo "start_foxglove.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
if [ "${#topics[@]}" -gt 0 ]; then
  args+=(-p "topics:=[$(IFS=,; echo "${topics[*]}")]")
fi
PKG="$(cd "$HERE/../ros2_ws/install/excavator_foxglove" && pwd)"
exec "$PKG/lib/excavator_foxglove/foxglove_bridge" --ros-args \
  --params-file "$PKG/share/excavator_foxglove/config/foxglove.yaml" ${args[@]+"${args[@]}"}
