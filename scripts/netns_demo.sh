#!/usr/bin/env bash
# The main job over a network: three hosts, each a Linux network namespace, joined by a bridge
# on a private test subnet (10.77.0.0/24), DDS over UDP only. Needs root. The namespaces, the
# bridge and the veths are made at start and removed at exit (also on Ctrl-C or a failure);
# leftovers of an earlier killed run with the same names are removed first.
#   sim      the simulator (start_sim.sh)
#   robot    state publisher, perception, planner, control, markers, task (start_*.sh)
#   station  the main job's client (demo), the recorder, the /clock listener that cuts the link
#
#   scripts/netns_demo.sh [--out DIR] [--cut S --cut-at T] [--keep] [--static-peers]
#                         [--loads N] [--domain ID] [--prefix P] [--lockstep-timeout S]
#                         [--truck X Y YAW] [--library DIR] [--record-images|--no-record]
#                         [--compressed] [--no-video] [--no-setup] [--clean]
#     --out DIR         outputs (default runs/netns_<date>): netns_summary.txt/json, link.txt/json,
#                       load1/ (and load2/ ...: each load's summary.txt/json), bag/, logs/
#     --cut S           take the robot's link down for S s of wall time (an outage lasts its
#                       wall time whatever the simulator does) during the first load, then up
#     --cut-at T        ... T s of sim time after the load motion starts (default 2.0: mid-swing,
#                       near the swing's top speed); synchronised on /clock, never on a sleep
#     --loads N         loads, each from a reset simulator after the first (default 1; 2 with
#                       --cut: the next load after the link is back)
#     --keep            leave the namespaces and the bridge (the processes are stopped); the next
#                       run, or --clean, removes them
#     --static-peers    no multicast between hosts (the bridge floods none): discovery by
#                       ROS_STATIC_PEERS, each host listing the two others
#     --domain ID       ROS_DOMAIN_ID (default 77; the namespaces isolate the run anyway)
#     --prefix P        names: P-sim, P-robot, P-station, P-br (default exc; 1 to 7 of [a-z0-9])
#     --lockstep-timeout S  the simulator's wall-time wait for a controller's command (default
#                       its own, 2 s); an outage shorter than it freezes sim time (docs/MULTIHOST.md)
#     --record-images   record every topic (--all) instead of all but the stereo images
#     --no-record       no bag
#     --compressed      the stereo images cross the links PNG-compressed (lossless): perception
#                       reads stereo/*/image_raw/compressed, and the bag records them
#     --no-video        no run.gif
#     --no-setup        skip scripts/setup.sh (the workspace must be built already)
#     --clean           remove the namespaces of this prefix and exit
# Exit status 0 when every load kept clear of the truck (0 contacts) and the last load
# succeeded (without --cut and with one load: the main job succeeded).
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
out="$ROOT/runs/netns_$(date +%Y%m%d_%H%M%S)"; cut=0; cut_at=2.0; keep=0; static=0; domain=77
loads=""; library="$ROOT/library"; truck=(1.0 6.0 0.0); lockstep_timeout=""; record=1
images=0; compressed=0; demo_args=(); clean_only=0; setup=1; prefix="${NETNS_PREFIX:-exc}"
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="$(realpath -m "$2")"; shift ;;
    --cut) cut="$2"; shift ;;
    --cut-at) cut_at="$2"; shift ;;
    --loads) loads="$2"; shift ;;
    --keep) keep=1 ;;
    --static-peers) static=1 ;;
    --domain) domain="$2"; shift ;;
    --prefix) prefix="$2"; shift ;;
    --lockstep-timeout) lockstep_timeout="$2"; shift ;;
    --truck) truck=("$2" "$3" "$4"); shift 3 ;;
    --library) library="$(realpath -m "$2")"; shift ;;
    --record-images) images=1 ;;
    --no-record) record=0 ;;
    --compressed) compressed=1 ;;
    --no-video) demo_args+=(--no-video) ;;
    --no-setup) setup=0 ;;
    --clean) clean_only=1 ;;
    -h|--help) sed -n '2,38p' "$0"; exit 0 ;;
    *) echo "netns_demo.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
num='^[0-9]+([.][0-9]+)?$'
[[ "$cut" =~ $num && "$cut_at" =~ $num ]] \
  || { echo "netns_demo.sh: --cut and --cut-at take seconds (e.g. 1 or 2.5)" >&2; exit 2; }
[ -z "$lockstep_timeout" ] || [[ "$lockstep_timeout" =~ $num ]] \
  || { echo "netns_demo.sh: --lockstep-timeout takes seconds" >&2; exit 2; }
[[ "$domain" =~ ^[0-9]+$ ]] && [ "$domain" -le 101 ] \
  || { echo "netns_demo.sh: --domain takes an id from 0 to 101" >&2; exit 2; }
cutting=$(awk -v c="$cut" 'BEGIN { print (c > 0) ? 1 : 0 }')
[ -n "$loads" ] || loads=$((1 + cutting))
[[ "$loads" =~ ^[1-9][0-9]*$ ]] || { echo "netns_demo.sh: --loads takes 1 or more" >&2; exit 2; }
if [ "$(id -u)" != 0 ]; then
  echo "netns_demo.sh: network namespaces need root (ip netns add)" >&2; exit 2
fi
export NETNS_PREFIX="$prefix" NETNS_STATIC_PEERS="$static"
if [ "$clean_only" = 1 ]; then
  source "$HERE/lib/netns.sh"
  netns_down; echo "[netns] removed the namespaces, veths and bridge of prefix $prefix"; exit 0
fi
if [ "$record" = 1 ] && [ -e "$out/bag" ]; then
  echo "netns_demo.sh: $out/bag exists (a bag is never overwritten): give a new --out" >&2; exit 2
fi
if [ "$setup" = 1 ]; then
  echo "[netns] setup"
  bash "$HERE/setup.sh"
fi
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
source "$HERE/lib/netns.sh"
netns_check || { echo "netns_demo.sh: this machine refuses 'ip netns add'" >&2; exit 2; }
# DDS over the network only: UDPv4 (Fast DDS's shared memory would join the hosts through
# /dev/shm, past the links), discovery beyond localhost, a domain of this run's own.
export FASTDDS_BUILTIN_TRANSPORTS=UDPv4 ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
export ROS_DOMAIN_ID="$domain"
unset ROS_LOCALHOST_ONLY ROS_STATIC_PEERS
mkdir -p "$out"
export PROCS_LOG_DIR="$out/logs"
mkdir -p "$PROCS_LOG_DIR"
BIN="$ROOT/ros2_ws/install"
TOOLS="$out/tools"
netns_write_tools "$TOOLS"
PY="$ROOT/.venv/bin/python"
sampler=""
stop_sampler() {
  # Before procs_stop, whose `wait` would wait for this loop too.
  if [ -n "$sampler" ]; then
    kill "$sampler" 2>/dev/null || true; wait "$sampler" 2>/dev/null || true
  fi
  sampler=""
}
finish() {
  local rc=$?
  trap - EXIT INT TERM
  set +e  # the cleanup goes on whatever fails in it (procs_stop of processes already ended)
  stop_sampler
  procs_stop
  if [ "$keep" = 1 ]; then
    echo "[netns] kept the namespaces: ip netns list; remove with $0 --prefix $prefix --clean"
  else
    netns_down && echo "[netns] removed the namespaces, veths and bridge"
  fi
  exit "$rc"
}
trap finish EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

echo "[netns] hosts: sim $(netns_addr sim), robot $(netns_addr robot), station" \
  "$(netns_addr station) on bridge $prefix-br; domain $domain;" \
  "$([ "$static" = 1 ] && echo 'no multicast, ROS_STATIC_PEERS' || echo 'multicast discovery')"
if [ "$static" = 1 ]; then netns_up --no-multicast; else netns_up; fi
# The counters every 0.5 s, while this script lives (a killed run leaves no loop behind).
( while kill -0 $$ 2>/dev/null; do netns_counters; sleep 0.5; done ) > "$out/counters.txt" \
  2>/dev/null &
sampler=$!
run_wall0=$(date +%s.%N)
sim_args=(-p "truck_pose:=[${truck[0]}, ${truck[1]}, ${truck[2]}]")
[ -n "$lockstep_timeout" ] && sim_args+=(-p "lockstep_timeout:=$lockstep_timeout")
echo "[netns] starting the graph (logs in $PROCS_LOG_DIR)"
netns_argv sim
procs_start sim "${NETNS_ARGV[@]}" "$HERE/start_sim.sh" "${sim_args[@]}"
netns_argv robot
procs_start state_publisher "${NETNS_ARGV[@]}" "$HERE/start_state_publisher.sh"
perception_args=()
[ "$compressed" = 1 ] && perception_args=(-p image_transport:=compressed)
procs_start perception "${NETNS_ARGV[@]}" "$HERE/start_perception.sh" \
  ${perception_args[@]+"${perception_args[@]}"}
procs_start planner "${NETNS_ARGV[@]}" "$HERE/start_planner.sh" --library "$library"
procs_start control "${NETNS_ARGV[@]}" "$HERE/start_control.sh"
procs_start markers "${NETNS_ARGV[@]}" "$HERE/start_markers.sh"
procs_start task "${NETNS_ARGV[@]}" "$HERE/start_task.sh"
netns_argv station
procs_start watch "${NETNS_ARGV[@]}" "$PY" "$TOOLS/watch.py" --timeline "$out/timeline.csv" \
  --events "$out/events.json" --cut "$cut" --cut-at "$cut_at" --robot-ns "$(netns_name robot)"
# As graph_wait_ready (lib/graph.sh), from the station: everything is heard over the links.
if ! netns_exec station "$BIN/excavator_bringup/lib/excavator_bringup/wait_ready" \
    --timeout 180 --topic /clock --topic /joint_states --topic /control/status \
    --service /dmp_planner/plan_load --service /mujoco_sim/reset \
    --topic /scan/upper --topic /scan/lower --topic /stereo/left/image_raw; then
  echo "[netns] the graph did not come up over the links; see $PROCS_LOG_DIR" >&2; exit 1
fi
echo "[netns] graph ready (heard from the station)"
if [ "$record" = 1 ]; then
  if [ "$images" = 1 ]; then
    # The images once: raw, or PNG with --compressed (a subscriber to either makes them cross).
    topics=(--all --exclude-regex '/compressed$')
    [ "$compressed" = 1 ] && topics=(--all --exclude-regex '/image_raw$')
  else
    # Every topic of the graph but the two image streams (18.4 MB per second of sim time
    # between them, docs/MULTIHOST.md): the station's link then carries about 1.5 MB per
    # second of sim time instead of 20, and the recorder keeps up.
    topics=(/clock /joint_states /tf /tf_static /robot_description /diagnostics
            /effort_controller/commands /control/status /control/task_trajectory
            /truck/pose /truck/load_goal /perception/obstacles /stereo/points
            /stereo/left/camera_info /stereo/right/camera_info /scan/upper /scan/lower
            /scan/low /sim/payload /sim/truck_pose /sim/clearance /sim/obstacles
            /visualization/markers /truck_pose_estimator/lasers/pose
            /truck_pose_estimator/stereo/pose /mujoco_sim/state)
    # PNG, about 6x smaller than raw (bench/bench_compression.py): the images, kept.
    [ "$compressed" = 1 ] && topics+=(/stereo/left/image_raw/compressed
                                      /stereo/right/image_raw/compressed)
  fi
  procs_start recorder "${NETNS_ARGV[@]}" "$HERE/record_demo.sh" "$out/bag" "${topics[@]}" --zstd
fi
spans="{\"run\": [$run_wall0, RUN_END]"
for ((k = 1; k <= loads; k++)); do
  if [ "$k" -gt 1 ]; then
    echo "[netns] load $k: resetting the simulator first"
    if ! netns_exec station "$PY" "$TOOLS/reset.py" 2>&1 | tee "$PROCS_LOG_DIR/reset$k.log"; then
      echo "[netns] the reset failed (logs/reset$k.log): no load $k" >&2; break
    fi
  fi
  echo "[netns] load $k of $loads$([ "$k" = 1 ] && [ "$cutting" = 1 ] && \
    echo ": the robot's link goes down for $cut s of wall time $cut_at s of sim time into the load motion")"
  w0=$(date +%s.%N)
  # Its exit status is the load's verdict, in load<k>/summary.json: the report reads that.
  netns_exec station "$BIN/excavator_bringup/lib/excavator_bringup/demo" --out "$out/load$k" \
    ${demo_args[@]+"${demo_args[@]}"} 2>&1 | tee "$PROCS_LOG_DIR/demo_load$k.log" || true
  w1=$(date +%s.%N)
  spans="$spans, \"load$k\": [$w0, $w1]"
done
echo "[netns] stopping the graph"
run_wall1=$(date +%s.%N)
stop_sampler
procs_stop || true  # (|| : errexit off inside it, for a process that has already ended)
[ "$record" = 1 ] && tail -n 3 "$PROCS_LOG_DIR/recorder.log" 2>/dev/null | sed 's/^/  /'
echo "${spans/RUN_END/$run_wall1}}" > "$out/spans.json"
rc=0
"$PY" "$TOOLS/report.py" --counters "$out/counters.txt" --timeline "$out/timeline.csv" \
  --spans "$out/spans.json" --events "$out/events.json" --out "$out" --loads "$loads" \
  --setup "$([ "$static" = 1 ] && echo static-peers || echo multicast)" || rc=$?
echo "[netns] outputs: $out"
exit "$rc"
