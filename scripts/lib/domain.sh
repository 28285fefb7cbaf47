# Sourced by the scripts that start a graph (lib/graph.sh, evaluate.sh): one graph per ROS
# domain on this machine. Each domain in use is held by an exclusive flock(2) on
# ${TMPDIR:-/tmp}/excavator_test_domains/ID.lock, the files that tests/graph.py's fresh_domain
# takes and skips too; the lock lasts while the script and what it starts keep fd 8 open.
# Whoever holds it exports EXCAVATOR_DOMAIN_HELD=ID, so that the scripts it starts on that
# domain (evaluate.sh's run_demo.sh per truck, the scripts a test starts) do not take it again.
#   domain_claim WHO     hold $ROS_DOMAIN_ID (default 0), or exit 1 naming who must give it up
#   domain_auto WHO      pick a domain that nobody holds (60..101, then 1..59; never 42) and hold it
_DOMAIN_DIR="${TMPDIR:-/tmp}/excavator_test_domains"

# _domain_lock ID: hold ID's lock on fd 8 and export it as held, or return 1 (fd 8 closed).
_domain_lock() {
  mkdir -p "$_DOMAIN_DIR"
  exec 8> "$_DOMAIN_DIR/$1.lock"
  if flock -n 8; then export EXCAVATOR_DOMAIN_HELD="$1"; return 0; fi
  exec 8>&-
  return 1
}

domain_claim() {
  local who="$1" d="${ROS_DOMAIN_ID:-0}"
  [ "${EXCAVATOR_DOMAIN_HELD:-}" = "$d" ] && return 0
  if ! _domain_lock "$d"; then
    echo "$who: ROS domain $d is in use by another graph on this machine (a test run or an" \
      "evaluation holds $_DOMAIN_DIR/$d.lock: fuser -v $_DOMAIN_DIR/$d.lock names it)." \
      "Run on another domain (ROS_DOMAIN_ID=N, or --domain auto where the script takes it)." >&2
    exit 1
  fi
}

domain_auto() {
  local who="$1" d
  for d in $(seq 60 101) $(seq 1 59); do
    [ "$d" = 42 ] && continue
    if _domain_lock "$d"; then export ROS_DOMAIN_ID="$d"; return 0; fi
  done
  echo "$who: every ROS domain in 1..101 is held by a graph on this machine" >&2
  exit 1
}
