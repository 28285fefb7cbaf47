#!/usr/bin/env bash
# N autonomous loads against random trucks (default 20), from a seed that it prints, with a
# table (evaluation.md, evaluation.json) and a plot (evaluation.png). Runs without a person.
#   scripts/evaluate.sh [N] [--seed S] [--out DIR] [--library DIR] [--workers W] [--ray ADDR]
#                       [--domain D|auto] [--share W:w]
#     --workers W   W graphs side by side, each on a ROS domain of its own (worker w runs the
#                   loads i with i % W == w: the same trucks as with one), merged into one table
#     --ray ADDR    the workers as Ray tasks (ADDR: a cluster's address, or 'local' for one on
#                   this machine); every host needs this repository at the same path, set up
#     --domain D    the ROS domain (default ROS_DOMAIN_ID, 42); auto: a free one, held locked
#     --share W:w   run only worker w's loads (what each worker runs)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
n=20; seed=(); out="$ROOT/runs/eval_$(date +%Y%m%d_%H%M%S)"; library="$ROOT/library"
workers=1; ray=""; domain=""; share="1:0"
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) seed=(--seed "$2"); shift ;;
    --out) out="$(realpath -m "$2")"; shift ;;
    --library) library="$(realpath -m "$2")"; shift ;;
    --workers) workers="$2"; shift ;;
    --ray) ray="$2"; shift ;;
    --domain) domain="$2"; shift ;;
    --share) share="$2"; shift ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    [0-9]*) n="$1" ;;
    *) echo "evaluate.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
case "$workers" in
  ''|*[!0-9]*|0) echo "evaluate.sh: --workers takes a number >= 1, got '$workers'" >&2; exit 2 ;;
esac
source "$HERE/env.sh"

# A ROS domain that no test (tests/graph.py's lock files) and no other worker holds; locked on
# fd 9, which this script and everything it starts keep open until they end.
free_domain() {
  local d dir="/tmp/excavator_test_domains"
  mkdir -p "$dir"
  for d in $(seq 60 101) $(seq 1 59); do
    [ "$d" = 42 ] && continue
    exec 9> "$dir/$d.lock"
    if flock -n 9; then ROS_DOMAIN_ID="$d"; export ROS_DOMAIN_ID; return 0; fi
    exec 9>&-
  done
  echo "evaluate.sh: no free ROS domain in 1..101" >&2; exit 1
}

if [ "$workers" -gt 1 ] || [ -n "$ray" ]; then
  # The workers need one seed: drawn here when none was given.
  [ "${#seed[@]}" -gt 0 ] || seed=(--seed "$(( $(date +%s) % 100000 ))")
  mkdir -p "$out"
  BIN="$ROOT/ros2_ws/install/excavator_bringup/lib/excavator_bringup"
  if [ -n "$ray" ]; then
    exec "$BIN/evaluate_ray" --address "$ray" --workers "$workers" --n "$n" \
      "${seed[@]}" --out "$out" --library "$library" --root "$ROOT"
  fi
  echo "[evaluate] $n loads on $workers workers, ${seed[*]}; outputs in $out/worker_*"
  pids=(); dirs=()
  for ((w = 0; w < workers; w++)); do
    dirs+=("$out/worker_$w")
    mkdir -p "$out/worker_$w"
    # A library of its own: a worker that learns a missing primitive writes it.
    if [ -d "$library" ] && [ ! -e "$out/worker_$w/library" ]; then
      cp -r "$library" "$out/worker_$w/library"
    fi
    "$0" "$n" "${seed[@]}" --out "$out/worker_$w" --library "$out/worker_$w/library" \
      --share "$workers:$w" --domain auto > "$out/worker_$w.log" 2>&1 &
    pids+=("$!")
  done
  trap 'kill -TERM "${pids[@]}" 2>/dev/null; wait; exit 143' INT TERM
  rc=0
  for ((w = 0; w < workers; w++)); do
    if wait "${pids[$w]}"; then
      echo "[evaluate] worker $w done"
    else
      rc=1; echo "[evaluate] worker $w failed: see $out/worker_$w.log" >&2
    fi
  done
  "$BIN/evaluate" --n "$n" --out "$out" --merge "${dirs[@]}" || rc=1
  echo "[evaluate] outputs: $out"
  exit "$rc"
fi

if [ "$domain" = auto ]; then
  free_domain
elif [ -n "$domain" ]; then
  export ROS_DOMAIN_ID="$domain"
fi
source "$HERE/lib/procs.sh"
GRAPH_TAG=evaluate
source "$HERE/lib/graph.sh"
echo "[evaluate] ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
graph_run_client "$out" "$library" evaluate --n "$n" --out "$out" --share "$share" \
  ${seed[@]+"${seed[@]}"}
