# Sourced: run a few nodes as child processes in the foreground, and end them all cleanly.
#   procs_start NAME CMD...   start a child (its output prefixed with [NAME], or into
#                             $PROCS_LOG_DIR/NAME.log when PROCS_LOG_DIR is set)
#   procs_wait                wait until Ctrl-C, SIGTERM, or any child exits; then stop them all
# Children get SIGTERM first (rclpy ends its nodes cleanly; SIGINT would be ignored, since a
# non-interactive shell starts background jobs with SIGINT ignored), SIGKILL after PROCS_GRACE s.
PROCS_PIDS=()
PROCS_NAMES=()
PROCS_GRACE="${PROCS_GRACE:-5}"

procs_start() {
  local name="$1"; shift
  # setsid: each child leads its own process group, so a stop reaches its helpers too.
  if [ -n "${PROCS_LOG_DIR:-}" ]; then
    mkdir -p "$PROCS_LOG_DIR"
    setsid "$@" > "$PROCS_LOG_DIR/$name.log" 2>&1 &
  else
    setsid "$@" > >(sed -u "s/^/[$name] /") 2>&1 &
  fi
  PROCS_PIDS+=("$!")
  PROCS_NAMES+=("$name")
}

procs_stop() {
  trap - INT TERM
  local pid i alive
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
      kill -KILL -- "-$pid" 2>/dev/null || kill -KILL "$pid" 2>/dev/null
    fi
  done
  wait 2>/dev/null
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
