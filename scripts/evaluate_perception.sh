#!/usr/bin/env bash
# Accuracy, rate and latency of the truck pose estimator against the simulator's ground truth.
# Starts the simulator (real time) and the estimator on a ROS domain of its own, sets random
# truck poses, and prints markdown tables (about 8 minutes here for the default 62 poses).
#   scripts/evaluate_perception.sh [--beside N] [--in-view N] [--seed S] [--check]
#     --beside N    poses beside the machine, out of the cameras' view (default 32)
#     --in-view N   poses in the cameras' view (default 30)
#     --check       exit 1 if a target of the fused estimate is missed
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in -h|--help) sed -n '2,8p' "$0"; exit 0 ;; esac
source "$HERE/env.sh"
exec python "$HERE/../bench/eval_perception.py" "$@"
