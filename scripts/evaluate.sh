#!/usr/bin/env bash
# N autonomous loads against random trucks (default 20), from a seed that it prints, with a
# table (evaluation.md, evaluation.json) and a plot (evaluation.png). Runs without a person.
#   scripts/evaluate.sh [N] [--seed S] [--out DIR] [--library DIR]
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
n=20; seed=(); out="$ROOT/runs/eval_$(date +%Y%m%d_%H%M%S)"; library="$ROOT/library"
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) seed=(--seed "$2"); shift ;;
    --out) out="$(realpath -m "$2")"; shift ;;
    --library) library="$(realpath -m "$2")"; shift ;;
    -h|--help) sed -n '2,4p' "$0"; exit 0 ;;
    [0-9]*) n="$1" ;;
    *) echo "evaluate.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
GRAPH_TAG=evaluate
source "$HERE/lib/graph.sh"
graph_run_client "$out" "$library" evaluate --n "$n" --out "$out" \
  ${seed[@]+"${seed[@]}"}
