# Sourced by run_demo.sh and the evaluations (after env.sh and procs.sh): the autonomy graph as
# seven processes (eight with the soil pile: the terrain maps), each from its own start script, ended on Ctrl-C, SIGTERM or failure. All but
# the simulator are respawned when they exit by themselves (procs_start --respawn: restarts in
# $PROCS_LOG_DIR/NAME.restarts); a simulator that ends is a fault of its own (its clock starts
# again), restarted only with GRAPH_RESPAWN_SIM=1 (scripts/fault_test.sh).
#   graph_start LIBRARY_DIR [start_sim.sh options ...]
#   graph_wait_ready [wait_ready options ...]   exit 1, naming what is missing, if it times out
#   graph_run_client OUT LIBRARY PROGRAM [ARGS ...]   the graph around one client program
#   graph_client CMD [ARGS ...]   a client program (that a signal to the script ends too)
# GRAPH_TAG (default graph), set before calling them, prefixes their lines.
_GRAPH_HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$_GRAPH_HERE/lib/domain.sh"

# The client program of graph_run_client, while it runs: a signal ends it too.
_GRAPH_CLIENT=''
_graph_stop_client() {
  if [ -n "$_GRAPH_CLIENT" ] && kill -0 "$_GRAPH_CLIENT" 2>/dev/null; then
    kill -TERM "$_GRAPH_CLIENT" 2>/dev/null
    wait "$_GRAPH_CLIENT" 2>/dev/null || true
  fi
}

# graph_client CMD...: the graph's client program, in the background and waited for; returns its
# status. Bash runs a trap only once its foreground command ends, so a SIGTERM to a script that
# ran its client in the foreground would wait for every load of an evaluation (the graph's
# supervisors, which share the script's name, ended at once; the simulator and the client went
# on). `wait` returns on the signal at once, and graph_start's trap ends the client first.
graph_client() {
  "$@" &
  _GRAPH_CLIENT=$!
  local rc=0
  wait "$_GRAPH_CLIENT" || rc=$?
  _GRAPH_CLIENT=''
  return "$rc"
}

# graph_traps: Ctrl-C and SIGTERM end the client and every child (procs_stop), then the script
# (130, 143); any other exit (an error under set -e) stops the children too: no supervisor
# may outlive the script.
graph_traps() {
  trap '_graph_stop_client; procs_stop; exit 130' INT
  trap '_graph_stop_client; procs_stop; exit 143' TERM
  trap 'procs_stop' EXIT
}

graph_start() {
  local library="$1"; shift
  domain_claim "${GRAPH_TAG:-graph}"  # one graph per ROS domain (lib/domain.sh)
  graph_traps
  echo "[${GRAPH_TAG:-graph}] starting the graph (logs in $PROCS_LOG_DIR)"
  local sim=()
  [ "${GRAPH_RESPAWN_SIM:-0}" = 1 ] && sim=(--respawn)
  procs_start ${sim[@]+"${sim[@]}"} sim "$_GRAPH_HERE/start_sim.sh" "$@"
  procs_start --respawn state_publisher "$_GRAPH_HERE/start_state_publisher.sh"
  # With the soil pile (start_sim.sh --pile X Y): its field (+-4.5 m; the circle round it) is
  # perception's dig zone,
  # where laser echoes are soil, not obstacles, and the terrain node maps it.
  local arg pile='' args=("$@") i
  for ((i = 0; i < ${#args[@]}; i++)); do
    if [ "${args[$i]}" = --pile ]; then
      pile="${args[$((i + 1))]:-9.5}, ${args[$((i + 2))]:--1.5}"
      [[ "${args[$((i + 1))]:-}" =~ ^-?[0-9.]+$ ]] || pile='9.5, -1.5'
    fi
  done
  if [ -n "$pile" ]; then
    procs_start --respawn perception "$_GRAPH_HERE/start_perception.sh" \
      -p "dig_zones:=[$pile, 6.4]"
  else
    procs_start --respawn perception "$_GRAPH_HERE/start_perception.sh"
  fi
  procs_start --respawn planner "$_GRAPH_HERE/start_planner.sh" --library "$library"
  procs_start --respawn control "$_GRAPH_HERE/start_control.sh"
  procs_start --respawn markers "$_GRAPH_HERE/start_markers.sh"
  if [ -n "$pile" ]; then
    procs_start --respawn task "$_GRAPH_HERE/start_task.sh" -p "dig_zone:=[$pile, 4.0]"
  else
    procs_start --respawn task "$_GRAPH_HERE/start_task.sh"
  fi
  if [ -n "$pile" ]; then
    procs_start --respawn terrain "$_GRAPH_HERE/start_terrain.sh"
  fi
}

graph_wait_ready() {
  if ! "$_GRAPH_HERE/../ros2_ws/install/excavator_bringup/lib/excavator_bringup/wait_ready" \
      --timeout 120 --topic /clock --topic /joint_states --topic /control/status \
      --service /dmp_planner/plan_load --service /mujoco_sim/reset "$@"; then
    echo "[${GRAPH_TAG:-graph}] the graph did not come up; see $PROCS_LOG_DIR" >&2
    procs_stop; exit 1
  fi
  echo "[${GRAPH_TAG:-graph}] graph ready"
}

# graph_run_client OUT LIBRARY PROGRAM [ARGS ...]: the whole graph with its logs in OUT/logs,
# then excavator_bringup's PROGRAM with ARGS (an evaluation), then the graph stopped. Exits with
# PROGRAM's status, after printing where the outputs are.
graph_run_client() {
  local out="$1" library="$2" program="$3"; shift 3
  mkdir -p "$out"
  export PROCS_LOG_DIR="$out/logs"
  graph_start "$library"
  graph_wait_ready
  local rc=0
  graph_client "$_GRAPH_HERE/../ros2_ws/install/excavator_bringup/lib/excavator_bringup/$program" \
    "$@" || rc=$?
  procs_stop
  echo "[${GRAPH_TAG:-graph}] outputs: $out"
  exit "$rc"
}
