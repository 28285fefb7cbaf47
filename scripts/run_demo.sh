#!/usr/bin/env bash
# The main job: an autonomous truck load in simulation, from the shipped demonstrations. It
# sets up (first run only takes long), starts the graph as separate processes (simulator,
# perception, planner, control, the task; with --single-pass or --record a recorder of every
# topic), learns the primitives
# from bags/ if the library lacks them, runs the job printing its progress, prints a summary and
# writes its outputs; then it ends every process it started. Exit status 0 only if it succeeded.
# By default the whole truck (--whole-truck): pass after pass, each bucket dug from the soil
# pile, until the truck holds its rated payload (about 8 minutes here). --single-pass is the
# first round's job: one load from a bucket the simulator filled (under a minute).
#
#   scripts/run_demo.sh [--out DIR] [--truck X Y YAW] [--single-pass | --whole-truck]
#                       [--pile X Y] [--target KG] [--primitive NAME] [--library DIR]
#                       [--demo-left BAG]
#                       [--demo-right BAG] [--return-left BAG] [--return-right BAG]
#                       [--record | --no-record] [--no-video]
#     --whole-truck    (the default) dig, load, dump and return until the truck holds its
#                      rated payload
#     --single-pass    one load from a bucket the simulator filled, no pile
#     --pile X Y       with --whole-truck: the pile's centre in base_link [m] (default 7.5 -1.5:
#                      36 t of its 45 t within the dig's 9 m reach, its foot 4.1 m out)
#     --target KG      with --whole-truck: the mass to load [kg] (default the truck's rated
#                      payload, 15000); the summary judges the load against it
#     --out DIR        outputs (default runs/demo_<date>): summary.txt/json, paths.png, run.gif,
#                      bag/ (MCAP of every topic), logs/ (each process's log)
#     --truck X Y YAW  the truck's pose in base_link [m, m, rad] (default 1.0 6.0 0.0)
#     --record         a bag of every topic in DIR/bag (the default with --single-pass; the
#                      whole truck's is large: 3 minutes of sim time, every image)
#     --no-record      no bag (the default with --whole-truck)
#     --primitive N    use this library entry instead of choosing by the truck's side
#     --library DIR    the DMP library (default <repo>/library)
#     --demo-left/right BAG    load demonstrations to learn from when the library lacks them
#                              (default bags/demo_load_<side>)
#     --return-left/right BAG  return demonstrations (default bags/demo_return_<side>; when
#                              missing, the load demonstration is learned played backwards)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
out="$ROOT/runs/demo_$(date +%Y%m%d_%H%M%S)"; truck=(1.0 6.0 0.0); library="$ROOT/library"
record=''; demo_args=(); pile=(7.5 -1.5); single=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="$(realpath -m "$2")"; shift ;;
    --truck) truck=("$2" "$3" "$4"); shift 3 ;;
    --pile) pile=("${2:?--pile needs X Y}" "${3:?--pile needs X Y}"); shift 2 ;;
    --single-pass) single=1 ;;
    --whole-truck) single=0 ;;
    --target) demo_args+=(--target "${2:?--target needs KG}"); shift ;;
    --primitive) demo_args+=(--primitive "$2"); shift ;;
    --library) library="$(realpath -m "$2")"; shift ;;
    --demo-left) demo_args+=(--demo-left "$(realpath -m "$2")"); shift ;;
    --demo-right) demo_args+=(--demo-right "$(realpath -m "$2")"); shift ;;
    --return-left) demo_args+=(--return-left "$(realpath -m "$2")"); shift ;;
    --return-right) demo_args+=(--return-right "$(realpath -m "$2")"); shift ;;
    --record) record=1 ;;
    --no-record) record=0 ;;
    --no-video) demo_args+=(--no-video) ;;
    -h|--help) sed -n '2,35p' "$0"; exit 0 ;;
    *) echo "run_demo.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
[ -n "$record" ] || record="$single"   # a bag by default for the single load only
if [ "$record" = 1 ] && [ -e "$out/bag" ]; then
  echo "run_demo.sh: $out/bag exists (a bag is never overwritten): give a new --out" >&2; exit 2
fi
echo "[demo] setup"
bash "$HERE/setup.sh"  # not piped: its progress reaches the screen as it happens
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
GRAPH_TAG=demo
source "$HERE/lib/graph.sh"
mkdir -p "$out"
export PROCS_LOG_DIR="$out/logs"
BIN="$ROOT/ros2_ws/install"
sim_args=(-p "truck_pose:=[${truck[0]}, ${truck[1]}, ${truck[2]}]")
if [ "$single" = 1 ]; then demo_args+=(--single-pass); else demo_args+=(--whole-truck); fi
ready=(--topic /scan/upper --topic /scan/lower --topic /stereo/left/image_raw)
if [ "$single" = 0 ]; then
  sim_args+=(--pile "${pile[0]}" "${pile[1]}")
  ready+=(--topic /sim/soil --topic /perception/pile_map)
fi
graph_start "$library" "${sim_args[@]}"
graph_wait_ready "${ready[@]}"
if [ "$record" = 1 ]; then
  # Not the compressed images: the raw ones are in the bag, and a subscriber to them makes
  # the simulator code every image (bench/bench_compression.py).
  procs_start recorder "$HERE/record_demo.sh" "$out/bag" --all --exclude-regex '/compressed$' \
    --zstd
fi
rc=0
graph_client "$BIN/excavator_bringup/lib/excavator_bringup/demo" --out "$out" \
  ${demo_args[@]+"${demo_args[@]}"} || rc=$?
echo "[demo] stopping the graph"
procs_stop
[ "$record" = 1 ] && tail -n 3 "$PROCS_LOG_DIR/recorder.log" 2>/dev/null | sed 's/^/  /'
echo "[demo] outputs: $out"
exit "$rc"
