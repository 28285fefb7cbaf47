# Sourced: run a few nodes as child processes in the foreground, and end them all cleanly.
#   procs_start NAME CMD...   start a child (its output prefixed with [NAME], or into
#                             $PROCS_LOG_DIR/NAME.log when PROCS_LOG_DIR is set)
#   procs_start --respawn NAME CMD...
#                             the same, supervised: a child that exits by itself (any status,
#                             a crash or a kill included) is started again after a delay of
#                             0.5 s, doubling at each restart in a row up to 8 s (back to 0.5 s
#                             once it has run 60 s), like launch's respawn with respawn_delay.
#                             Each restart is logged into its log ("[procs] NAME exited ...");
#                             $PROCS_LOG_DIR/NAME.restarts holds the count (0 at the start).
#                             A child that procs_stop ends is not started again.
#   procs_wait                wait until Ctrl-C, SIGTERM, or any child exits (a supervised one
#                             only when its supervisor does); then stop them all
# With PROCS_LOG_DIR, $PROCS_LOG_DIR/NAME.pid holds the pid of the child running now (the one
# that leads its process group), for tools that inject faults.
# Children get SIGTERM first (rclpy ends its nodes cleanly; SIGINT would be ignored, since a
# non-interactive shell starts background jobs with SIGINT ignored), SIGKILL after PROCS_GRACE s.
PROCS_PIDS=()
PROCS_NAMES=()
PROCS_PIDFILES=()   # per child: the file with the supervised child's pid ('' if unsupervised)
PROCS_GRACE="${PROCS_GRACE:-5}"
PROCS_RESPAWN_DELAYS=(0.5 1 2 4 8)   # [s] wall time before the 1st, 2nd, ... restart in a row
PROCS_RESPAWN_RESET=60               # [s] a child that ran this long starts the delays again

_procs_launch() {  # NAME CMD...: one child in a session of its own; sets _PROCS_CHILD
  local name="$1"; shift
  # setsid: each child leads its own process group, so a stop reaches its helpers too.
  # Without PROCS_LOG_DIR in its environment: a start script that runs children of its own
  # (start_sim.sh, start_control.sh) writes their lines, prefixed, into this child's log,
  # rather than into files of the same names (control.log, control.pid) in the same folder.
  if [ -n "${PROCS_LOG_DIR:-}" ]; then
    setsid env -u PROCS_LOG_DIR "$@" >> "$PROCS_LOG_DIR/$name.log" 2>&1 &
  else
    setsid "$@" > >(sed -u "s/^/[$name] /") 2>&1 &
  fi
  _PROCS_CHILD=$!
}

_procs_note() {  # NAME TEXT: a line into the child's log (or prefixed, on stderr)
  if [ -n "${PROCS_LOG_DIR:-}" ]; then
    echo "[procs] $2" >> "$PROCS_LOG_DIR/$1.log"
  fi
  echo "[procs] $2" >&2
}

# The supervisor: a background subshell that starts the child, waits for it and starts it
# again; SIGTERM (procs_stop) ends the child and then itself, without a restart.
_procs_supervise() {
  local name="$1" pidfile="$2"; shift 2
  local child=0 stopping=0 rc began restarts=0 k=0 delay sleeper
  trap 'stopping=1; if [ "$child" -gt 0 ]; then
          kill -TERM -- "-$child" 2>/dev/null || kill -TERM "$child" 2>/dev/null; fi' TERM
  trap '' INT
  [ -n "${PROCS_LOG_DIR:-}" ] && echo 0 > "$PROCS_LOG_DIR/$name.restarts"
  while :; do
    began=$SECONDS
    _procs_launch "$name" "$@"
    child=$_PROCS_CHILD
    echo "$child" > "$pidfile"
    # A stop that came between the exit and this start: end the new child at once.
    [ "$stopping" = 1 ] && { kill -TERM -- "-$child" 2>/dev/null || kill -TERM "$child" 2>/dev/null; }
    while :; do   # a trapped signal interrupts wait: wait again until the child is gone
      rc=0; wait "$child" 2>/dev/null || rc=$?   # (2>: not bash's "Killed" job line)
      kill -0 "$child" 2>/dev/null || break
    done
    child=0
    [ "$stopping" = 1 ] && exit 0
    if [ $((SECONDS - began)) -ge "$PROCS_RESPAWN_RESET" ]; then k=0; fi
    delay="${PROCS_RESPAWN_DELAYS[$k]}"
    [ "$k" -lt $((${#PROCS_RESPAWN_DELAYS[@]} - 1)) ] && k=$((k + 1))
    restarts=$((restarts + 1))
    _procs_note "$name" "$name exited by itself (status $rc) after $((SECONDS - began)) s; restart $restarts in $delay s"
    if [ -n "${PROCS_LOG_DIR:-}" ]; then
      echo "$restarts" > "$PROCS_LOG_DIR/$name.restarts.tmp"
      mv -f "$PROCS_LOG_DIR/$name.restarts.tmp" "$PROCS_LOG_DIR/$name.restarts"
    fi
    sleep "$delay" & sleeper=$!
    wait "$sleeper" 2>/dev/null || true
    kill "$sleeper" 2>/dev/null || true
    [ "$stopping" = 1 ] && exit 0
  done
}

procs_start() {
  local respawn=0
  if [ "$1" = --respawn ]; then respawn=1; shift; fi
  local name="$1"; shift
  local pidfile=''
  if [ -n "${PROCS_LOG_DIR:-}" ]; then
    mkdir -p "$PROCS_LOG_DIR"
    : > "$PROCS_LOG_DIR/$name.log"
    pidfile="$PROCS_LOG_DIR/$name.pid"
  fi
  if [ "$respawn" = 1 ]; then
    if [ -z "$pidfile" ]; then
      [ -n "${_PROCS_RUN_DIR:-}" ] || _PROCS_RUN_DIR="$(mktemp -d -t procs.XXXXXX)"
      pidfile="$_PROCS_RUN_DIR/$name.pid"
    fi
    _procs_supervise "$name" "$pidfile" "$@" &
    PROCS_PIDS+=("$!")
    PROCS_PIDFILES+=("$pidfile")
  else
    _procs_launch "$name" "$@"
    PROCS_PIDS+=("$_PROCS_CHILD")
    PROCS_PIDFILES+=('')
    [ -n "$pidfile" ] && echo "$_PROCS_CHILD" > "$pidfile"
  fi
  PROCS_NAMES+=("$name")
}

procs_stop() {
  trap - INT TERM
  local pid i alive child
  for pid in "${PROCS_PIDS[@]}"; do kill -TERM -- "-$pid" 2>/dev/null || kill -TERM "$pid" 2>/dev/null; done
  for ((i = 0; i < PROCS_GRACE * 10; i++)); do
    alive=0
    for pid in "${PROCS_PIDS[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  for i in "${!PROCS_PIDS[@]}"; do
    pid="${PROCS_PIDS[$i]}"
    if kill -0 "$pid" 2>/dev/null; then
      echo "[procs] ${PROCS_NAMES[$i]} ($pid) did not stop in ${PROCS_GRACE}s; killing it" >&2
      if [ -n "${PROCS_PIDFILES[$i]}" ]; then   # the supervisor first, then its child
        kill -KILL "$pid" 2>/dev/null
        child="$(cat "${PROCS_PIDFILES[$i]}" 2>/dev/null || true)"
        [ -n "$child" ] && { kill -KILL -- "-$child" 2>/dev/null || kill -KILL "$child" 2>/dev/null; }
      else
        kill -KILL -- "-$pid" 2>/dev/null || kill -KILL "$pid" 2>/dev/null
      fi
    fi
  done
  wait 2>/dev/null
  [ -n "${_PROCS_RUN_DIR:-}" ] && rm -rf "$_PROCS_RUN_DIR"
  PROCS_PIDS=(); PROCS_NAMES=(); PROCS_PIDFILES=()   # a second stop has nothing to do
  return 0
}

procs_wait() {
  local rc=0
  trap 'procs_stop; exit 130' INT
  trap 'procs_stop; exit 143' TERM
  wait -n "${PROCS_PIDS[@]}" || rc=$?
  echo "[procs] a node exited (status $rc); stopping the others" >&2
  procs_stop
  return "$rc"
}
