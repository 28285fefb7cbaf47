#!/usr/bin/env bash
# Whole trucks against random truck and pile poses (default 10), or with --single-pass N
# single loads against random trucks (default 20), from a seed that it prints, with a table
# (evaluation.md, evaluation.json) and, for single loads, a plot (evaluation.png). Runs without
# a person.
#   scripts/evaluate.sh [N] [--seed S] [--out DIR] [--library DIR] [--workers W] [--ray ADDR]
#                       [--domain D|auto] [--share W:w] [--single-pass | --whole-truck]
#                       [--target KG]
#     --workers W   W graphs side by side, each on a ROS domain of its own (worker w runs the
#                   loads i with i % W == w: the same trucks as with one), merged into one table
#     --ray ADDR    the workers as Ray tasks (ADDR: a cluster's address, or 'local' for one on
#                   this machine); every host needs this repository at the same path, set up
#     --domain D    the ROS domain (default ROS_DOMAIN_ID, 42); auto: a free one, held locked
#     --share W:w   run only worker w's loads (what each worker runs)
#     --whole-truck (the default) N whole trucks (default 10), each against a random truck and
#                   pile pose: run_demo.sh --whole-truck --truck X Y YAW --pile X Y, a graph of
#                   its own each (evaluate_trucks draws the poses and writes the report); one
#                   worker
#     --single-pass one load a truck from a bucket the simulator filled (the first round's
#                   evaluation; --workers, --ray and --share need it)
#     --target KG   with --whole-truck: the mass to load in each truck (default its rated 15 t)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
n=20; seed=(); out="$ROOT/runs/eval_$(date +%Y%m%d_%H%M%S)"; library="$ROOT/library"
workers=1; ray=""; domain=""; share="1:0"; whole=1; target=(); n_given=0
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) seed=(--seed "$2"); shift ;;
    --out) out="$(realpath -m "$2")"; shift ;;
    --library) library="$(realpath -m "$2")"; shift ;;
    --workers) workers="$2"; shift ;;
    --ray) ray="$2"; shift ;;
    --domain) domain="$2"; shift ;;
    --share) share="$2"; shift ;;
    --single-pass) whole=0 ;;
    --whole-truck) whole=1 ;;
    --target) target=(--target "${2:?--target needs KG}"); shift ;;
    -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
    [0-9]*) n="$1"; n_given=1 ;;
    *) echo "evaluate.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
case "$workers" in
  ''|*[!0-9]*|0) echo "evaluate.sh: --workers takes a number >= 1, got '$workers'" >&2; exit 2 ;;
esac
source "$HERE/env.sh"

source "$HERE/lib/domain.sh"

if [ "$whole" = 1 ]; then
  if [ "$workers" != 1 ] || [ -n "$ray" ] || [ "$share" != 1:0 ]; then
    echo "evaluate.sh: --workers, --ray and --share run single loads only so far (add" \
      "--single-pass); the whole trucks run one after another (drop them)" >&2; exit 2
  fi
  [ "$n_given" = 1 ] || n=10
  [ "${#seed[@]}" -gt 0 ] || seed=(--seed "$(( $(date +%s) % 100000 ))")
  if [ "$domain" = auto ]; then
    domain_auto evaluate.sh
  else
    [ -z "$domain" ] || export ROS_DOMAIN_ID="$domain"
    domain_claim evaluate.sh  # held for every truck, not only while each one's graph runs
  fi
  BIN="$ROOT/ros2_ws/install/excavator_bringup/lib/excavator_bringup"
  mkdir -p "$out"
  "$BIN/evaluate_trucks" poses --n "$n" "${seed[@]}" > "$out/poses.txt"
  echo "[evaluate] $n whole trucks, ${seed[*]}, ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}; outputs in $out"
  child=""
  trap '[ -n "$child" ] && kill -TERM "$child" 2>/dev/null; wait; exit 143' INT TERM
  while read -r i tx ty tyaw px py <&3; do
    echo "[evaluate] truck $((i + 1)) of $n: the truck at $tx $ty $tyaw, the pile at $px $py"
    # Its own graph: the pile's place is the simulator's (a reset restores it there). In the
    # background, so that a SIGTERM here reaches it through the trap.
    "$HERE/run_demo.sh" --whole-truck --truck "$tx" "$ty" "$tyaw" --pile "$px" "$py" \
      --out "$out/truck_$i" --library "$library" --no-video --no-record \
      ${target[@]+"${target[@]}"} < /dev/null > "$out/truck_$i.log" 2>&1 &
    child=$!
    if wait "$child"; then r=SUCCESS; else r="not successful (exit $?)"; fi
    child=""
    echo "[evaluate] truck $((i + 1)): $r; $(grep -m1 '^truck payload' "$out/truck_$i.log" || \
      echo "no summary: see $out/truck_$i.log")"
  done 3< "$out/poses.txt"
  trap - INT TERM
  exec "$BIN/evaluate_trucks" report --n "$n" "${seed[@]}" --out "$out"
fi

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
    "$0" "$n" --single-pass "${seed[@]}" --out "$out/worker_$w" \
      --library "$out/worker_$w/library" --share "$workers:$w" --domain auto \
      > "$out/worker_$w.log" 2>&1 &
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
  domain_auto evaluate.sh
else
  [ -z "$domain" ] || export ROS_DOMAIN_ID="$domain"
  domain_claim evaluate.sh
fi
source "$HERE/lib/procs.sh"
GRAPH_TAG=evaluate
source "$HERE/lib/graph.sh"
echo "[evaluate] ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
graph_run_client "$out" "$library" evaluate --n "$n" --out "$out" --share "$share" \
  ${seed[@]+"${seed[@]}"}
