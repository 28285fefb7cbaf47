#!/usr/bin/env bash
# Replay a bag with its recorded timing, byte for byte, and /clock. Foreground; Ctrl-C stops.
#
#   scripts/play_bag.sh BAG [--rate R] [--topics T ...] [--remap OLD:=NEW ...] [--no-clock]
#                           [--loop] [--clock-rate HZ] [--delay S] [--wait-for-subscribers S]
#     /clock: the bag's own /clock messages if it has them, else one made from the bag's times
#     at --clock-rate Hz; --no-clock publishes none.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in -h|--help) sed -n '2,7p' "$0"; exit 0 ;; esac
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_bags/lib/excavator_bags/play_bag" "$@"
