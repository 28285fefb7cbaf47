#!/usr/bin/env bash
# The fault suite: the graph under its supervisor (every node but the simulator respawned), and
# for each fault and each of N moments drawn along a load's swing (full bucket, sim time): a
# load of one pass with the fault injected at that moment, judged (no contact with the truck,
# the arm held within 5 cm where it was stopped, the payload counted, the failed part named),
# then the fault cleared and the next load, which must succeed. Writes fault_table.md/.json.
# Exit status 0 only if every row passed. (excavator_bringup's fault_test.py, faults.py)
#
#   scripts/fault_test.sh [--faults a,b,...] [--moments N] [--seed S] [--out DIR]
#                         [--library DIR] [--no-stereo] [--recover-from start|held]
#     --faults     of control_kill, planner_kill, perception_kill, recorder_kill, laser_stop,
#                  laser_nan, laser_inf, stereo_freeze, sim_restart (default: all but
#                  recorder_kill and sim_restart)
#     --moments N  moments per fault (default 1)
#     --seed S     the moments' seed (default: from the clock, printed)
#     --out DIR    outputs (default runs/faults_<date>): fault_table.md/.json, logs/ (each
#                  process's log, pid and restart count), arm/ (each row's pivot and joint
#                  speed around the fault, CSV), bags/ (with recorder_kill)
#     --no-stereo  the simulator without its stereo process (faster; not with stereo_freeze)
#     --recover-from  the next load after a reset (start, the default) or from where the arm
#                  was held (held)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
out="$ROOT/runs/faults_$(date +%Y%m%d_%H%M%S)"; library="$ROOT/library"; args=(); sim=()
faults=''
while [ $# -gt 0 ]; do
  case "$1" in
    --faults) faults="$2"; args+=(--faults "$2"); shift ;;
    --moments) args+=(--moments "$2"); shift ;;
    --seed) args+=(--seed "$2"); shift ;;
    --out) out="$(realpath -m "$2")"; shift ;;
    --library) library="$(realpath -m "$2")"; shift ;;
    --no-stereo) sim+=(--no-stereo) ;;
    --recover-from) args+=(--recover-from "$2"); shift ;;
    -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
    *) echo "fault_test.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
GRAPH_TAG=faults
source "$HERE/lib/graph.sh"
mkdir -p "$out"
export PROCS_LOG_DIR="$out/logs"
# sim_restart: the simulator too is started again when it dies (graph.sh).
case ",$faults," in *,sim_restart,*) export GRAPH_RESPAWN_SIM=1 ;; esac
graph_start "$library" ${sim[@]+"${sim[@]}"}
graph_wait_ready --topic /scan/upper
case ",$faults," in *,recorder_kill,*)
  # Respawned into a new bag each time: a bag directory is never written twice.
  mkdir -p "$out/bags"
  procs_start --respawn recorder bash -c 'exec "$0" "$1/bag_$(date +%Y%m%d_%H%M%S_%N)"' \
    "$HERE/record_demo.sh" "$out/bags" ;;
esac
rc=0
graph_client "$ROOT/ros2_ws/install/excavator_bringup/lib/excavator_bringup/fault_test" \
  --out "$out" --log-dir "$PROCS_LOG_DIR" ${args[@]+"${args[@]}"} || rc=$?
procs_stop
echo "[faults] outputs: $out"
exit "$rc"
