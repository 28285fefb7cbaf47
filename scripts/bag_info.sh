#!/usr/bin/env bash
# Topics, types, counts, QoS and duration of a bag (MCAP or sqlite3), like `ros2 bag info`.
# A bag whose recorder was killed is recovered from its complete chunks, with a note.
#
#   scripts/bag_info.sh BAG [--strict] [--json]
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in -h|--help) sed -n '2,5p' "$0"; exit 0 ;; esac
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_bags/lib/excavator_bags/bag_info" "$@"
