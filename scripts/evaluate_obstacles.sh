#!/usr/bin/env bash
# N autonomous loads with random obstacles (default 30: poles, low objects, a person walking,
# a blocked swing; see excavator_bringup/scenarios.py), from a seed that it prints, with a
# table (evaluation_obstacles.md, .json). Runs without a person.
#   scripts/evaluate_obstacles.sh [N] [--seed S] [--out DIR] [--library DIR] [--only K,K...]
#     --only K,K...  run only these loads of the seed (0-based): the same trucks and scenarios
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
n=30; seed=(); only=(); out="$ROOT/runs/eval_obstacles_$(date +%Y%m%d_%H%M%S)"; library="$ROOT/library"
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) seed=(--seed "$2"); shift ;;
    --out) out="$(realpath -m "$2")"; shift ;;
    --library) library="$(realpath -m "$2")"; shift ;;
    --only) only=(--only "$2"); shift ;;
    -h|--help) sed -n '2,6p' "$0"; exit 0 ;;
    [0-9]*) n="$1" ;;
    *) echo "evaluate_obstacles.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
GRAPH_TAG=evaluate_obstacles
source "$HERE/lib/graph.sh"
graph_run_client "$out" "$library" evaluate_obstacles --n "$n" --out "$out" --library "$library" \
  ${seed[@]+"${seed[@]}"} ${only[@]+"${only[@]}"}
