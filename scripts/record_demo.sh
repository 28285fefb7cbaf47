#!/usr/bin/env bash
# Record a demonstration into a new rosbag2 bag (MCAP), byte for byte, stamped with sim time.
# Runs in the foreground; Ctrl-C or SIGTERM closes the bag and prints the per-topic counts.
#
#   scripts/record_demo.sh OUT [TOPIC ...] [--all] [--exclude-regex RE] [--zstd] [--wall-time]
#                          [--flush-period S]
#     OUT       a new directory (never overwritten)
#     TOPIC     what to record (default: /clock /joint_states /sim/payload /truck/pose
#               /teleop/command /effort_controller/commands /demo/marker); topics that appear
#               later are picked up; /demo/marker ('start', 'stop') is always recorded
#     --all     every topic but /rosout, /parameter_events and hidden ones
#     --exclude-regex RE   with --all: not the topics it matches (e.g. '/compressed$')
#     --zstd    zstd-compressed MCAP chunks
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in -h|--help) sed -n '2,15p' "$0"; exit 0 ;; esac
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_bags/lib/excavator_bags/record_demo" "$@"
