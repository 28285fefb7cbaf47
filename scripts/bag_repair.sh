#!/usr/bin/env bash
# Rewrite a bag whose recorder was killed (MCAP without footer, provisional metadata.yaml) as a
# closed, indexed, zstd MCAP bag with a true metadata.yaml, every message byte for byte, like
# `ros2 bag reindex`. In place, the original is kept as BAG.orig; a sound bag is left alone.
#
#   scripts/bag_repair.sh BAG [--out DIR] [--json]
#     --out DIR  write the repaired bag to DIR (new) and leave BAG untouched
#     exit 0: repaired, or nothing to repair; 1: the bag cannot be repaired (says why); 2: usage
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in -h|--help) sed -n '2,8p' "$0"; exit 0 ;; esac
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_bags/lib/excavator_bags/bag_repair" "$@"
