#!/usr/bin/env bash
# Make the shipped operator demonstrations bags/demo_load_<side> and bags/demo_return_<side>: for
# each side, the real simulator (start_sim.sh --no-stereo --no-lasers; the truck at its default
# pose for that side), control (start_control.sh), the real recorder (record_demo.sh, default
# topics, --zstd) and the scripted operator, which drives through /teleop/command like a person
# at teleop.sh. The load: lift and swing over the bed, opening the bucket as the swing slows
# down. Then, the arm held over the bed and a new recording, the return: swing back to the dig
# pose, closing the bucket and lowering it once clear of the truck. Control runs with an
# expert's teleop limits (swing 0.6 rad/s^2, operator_profile.DEMO_TELEOP). Everything is stopped
# cleanly after each side. The operator is deterministic (seeded, sim time); the physics run is
# not bit for bit (DDS timing, the payload's particles), so two runs differ by millimetres. The
# simulator runs at real-time factor 1: about 40 s of wall time a side.
#
#   scripts/make_demo_bags.sh [--side left|right|both] [--seed-left N] [--seed-right N]
#                             [--out DIR] [--force] [--keep-logs]
#   scripts/make_demo_bags.sh --dig [--seed-dig N] [--pile X Y] [--out DIR] [--force]
#     --dig         make bags/demo_approach and bags/demo_dig instead: the simulator with the
#                   soil pile (start_sim.sh --pile X Y, default 9.5 -1.5), the operator's approach
#                   from the start pose to the entry above the pile's face, then the dig: into
#                   the face, the drag that fills the bucket, the curl and the lift to the
#                   load's start (seed default 3)
#     --side        which bag(s) to make (default both)
#     --seed-left   the operator's seed for the left load (default 1)
#     --seed-right  the operator's seed for the right load (default 2)
#     --out DIR     where the bags go (default <repo>/bags); DIR/demo_{load,return}_<side>
#     --force       replace a bag that exists (otherwise refuse)
#     --keep-logs   keep the processes' logs (their folder is printed) instead of deleting them
# Uses ROS_DOMAIN_ID as set (scripts/env.sh's default otherwise): nothing else may run on it.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
sides=(left right); seed_left=1; seed_right=2; out="$ROOT/bags"; force=0; keep=0
dig=0; seed_dig=3; pile_x=9.5; pile_y=-1.5; record_topics=()
while [ $# -gt 0 ]; do
  case "$1" in
    --side)
      case "${2:-}" in left|right) sides=("$2") ;; both) sides=(left right) ;;
        *) echo "make_demo_bags.sh: --side takes left, right or both" >&2; exit 2 ;; esac
      shift ;;
    --seed-left) seed_left="${2:?--seed-left needs a number}"; shift ;;
    --seed-right) seed_right="${2:?--seed-right needs a number}"; shift ;;
    --out) out="${2:?--out needs a directory}"; shift ;;
    --force) force=1 ;;
    --dig) dig=1 ;;
    --seed-dig) seed_dig="${2:?--seed-dig needs a number}"; shift ;;
    --pile) pile_x="${2:?--pile needs X Y}"; pile_y="${3:?--pile needs X Y}"; shift 2 ;;
    --keep-logs) keep=1 ;;
    -h|--help) sed -n '2,27p' "$0"; exit 0 ;;
    *) echo "make_demo_bags.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
source "$HERE/env.sh"
LIB="$ROOT/ros2_ws/install/excavator_control/lib/excavator_control"
work="$(mktemp -d /tmp/make_demo_bags.XXXXXX)"
PIDS=()

log() { echo "[make_demo_bags] $*"; }

start() {  # NAME CMD...: a child in a process group of its own, output into $work/NAME.log
  local name="$1"; shift
  setsid "$@" > "$work/$name.log" 2>&1 &
  PIDS+=("$!")
  eval "PID_$name=$!"
}

stop_pid() {  # PID [GRACE]: SIGTERM to its group, SIGKILL after GRACE s
  local pid="$1" grace="${2:-15}" i
  kill -0 "$pid" 2>/dev/null || return 0
  kill -TERM -- "-$pid" 2>/dev/null || kill -TERM "$pid" 2>/dev/null || true
  for ((i = 0; i < grace * 10; i++)); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2>/dev/null; then
    log "process $pid did not stop in ${grace}s; killing it"
    kill -KILL -- "-$pid" 2>/dev/null || kill -KILL "$pid" 2>/dev/null || true
  fi
  wait "$pid" 2>/dev/null || true
}

stop_all() {
  local i
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do stop_pid "${PIDS[$i]}"; done
  PIDS=()
}

cleanup() {
  stop_all
  if [ "$keep" = 1 ]; then log "logs in $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

wait_log() {  # NAME WORDS TIMEOUT: wait until NAME's log has WORDS
  local name="$1" words="$2" timeout="$3" i
  for ((i = 0; i < timeout * 10; i++)); do
    grep -q -- "$words" "$work/$name.log" 2>/dev/null && return 0
    sleep 0.1
  done
  log "timed out after ${timeout}s waiting for '$words' from $name; its log:"
  tail -n 30 "$work/$name.log" >&2 || true
  return 1
}

record_one() {  # SIDE SEED TASK DEST [ARGS...]: a recorder and the scripted operator for one
  # demonstration; ARGS go to the operator
  local side="$1" seed="$2" task="$3" dest="$4" rc=0 name="$(basename "$4")"
  shift 4
  # The recorder first (its 'start' marker and the arm at rest open the bag), then the operator,
  # which waits for control to hold the arm and for the recorder to subscribe to its commands
  # (2 subscribers), and keeps the arm at rest for 1 s before it moves.
  start recorder "$HERE/record_demo.sh" "$work/$name" ${record_topics[@]+"${record_topics[@]}"} --zstd
  wait_log recorder 'recording /joint_states' 60 || return 1
  wait_log recorder 'recording /effort_controller/commands' 60 || return 1
  start operator "$LIB/scripted_operator" --side "$side" --task "$task" --seed "$seed" \
    --wait-subscribers 2 "$@"
  wait "$PID_operator" || rc=$?
  if [ "$rc" != 0 ]; then
    log "the scripted operator failed ($rc); its log:"; tail -n 20 "$work/operator.log" >&2
    return 1
  fi
  sleep 0.5  # the last zero commands and the arm at rest go into the bag
  stop_pid "$PID_recorder" 20
  grep -v '^\[' "$work/recorder.log" | sed 's/^/  /' || true
  rm -rf "$dest"
  mkdir -p "$out"
  mv "$work/$name" "$dest"
  log "$side $task: $dest ($(du -sh "$dest" | cut -f1))"
  sed -n 's/^\(\[INFO\] \[[0-9.]*\] \[scripted_operator\]: \)//p' "$work/operator.log" \
    | sed 's/^/  operator: /'
  mv "$work/operator.log" "$work/operator_$task.log"
  mv "$work/recorder.log" "$work/recorder_$task.log"
}

make_one() {  # SIDE SEED: the load, then (the arm held over the bed) the return
  local side="$1" seed="$2" sim_args=(--no-stereo --no-lasers) d
  for d in "$out/demo_load_$side" "$out/demo_return_$side"; do
    if [ -e "$d" ] && [ "$force" != 1 ]; then
      log "$d exists; give --force to replace it"; return 1
    fi
  done
  [ "$side" = right ] && sim_args+=(-p "truck_pose:=[1.0, -6.0, 0.0]")
  log "$side: simulator, control, scripted operator (seed $seed), recorder on domain $ROS_DOMAIN_ID"
  start sim "$HERE/start_sim.sh" "${sim_args[@]}"
  # An expert's teleop limits (excavator_control.operator_profile.DEMO_TELEOP).
  start control "$HERE/start_control.sh" -p "joint_controller:teleop_accel_limit:=[0.6, 1.0, 1.5, 6.0]" \
    -p joint_controller:teleop_task_speed_limit:=4.0
  wait_log control 'trajectory follower:' 90 || return 1
  record_one "$side" "$seed" load "$out/demo_load_$side" || return 1
  record_one "$side" "$seed" return "$out/demo_return_$side" || return 1
  stop_all
}

make_dig() {  # SEED: the approach to the pile's face (demo_approach), then the dig (demo_dig)
  local seed="$1" rc=0
  local d
  for d in "$out/demo_approach" "$out/demo_dig"; do
    if [ -e "$d" ] && [ "$force" != 1 ]; then
      log "$d exists; give --force to replace it"; return 1
    fi
  done
  log "dig: simulator with the pile at ($pile_x, $pile_y), control, scripted operator (seed $seed)"
  # The 30 t pile that the scripted operator's dig profile models (dig_profile.pile_surface).
  start sim "$HERE/start_sim.sh" --no-stereo --no-lasers --pile "$pile_x" "$pile_y" \
    -p pile_mass:=30000.0
  start control "$HERE/start_control.sh" -p "joint_controller:teleop_accel_limit:=[0.6, 1.0, 1.5, 6.0]" \
    -p joint_controller:teleop_task_speed_limit:=4.0
  wait_log control 'trajectory follower:' 90 || return 1
  # The default topics and the soil's masses (what the dig took into the bucket).
  record_topics=(/clock /joint_states /sim/payload /sim/soil /teleop/command
                 /effort_controller/commands)
  record_one left "$seed" approach "$out/demo_approach" --pile "$pile_x" "$pile_y" || return 1
  record_one left "$seed" dig "$out/demo_dig" --pile "$pile_x" "$pile_y" || return 1
  stop_all
}

if [ "$dig" = 1 ]; then
  make_dig "$seed_dig" || { log "dig failed"; exit 1; }
  exit 0
fi

for side in "${sides[@]}"; do
  seed="$seed_left"; [ "$side" = right ] && seed="$seed_right"
  make_one "$side" "$seed" || { log "$side failed"; exit 1; }
done
