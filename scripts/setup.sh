#!/usr/bin/env bash
# Install and build everything: Debian packages, the .venv with pinned wheels, and the colcon
# workspace. Idempotent: a second run with nothing changed takes a few seconds.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3
log() { printf '[setup] %s\n' "$*"; }
# One setup at a time per checkout: a second one waits for the first instead of racing it.
exec 9>"/tmp/excavator-setup-$(printf '%s' "$ROOT" | sha256sum | cut -c1-12).lock"
flock 9

# 1. Debian packages: open3d needs libusb; headless MuJoCo rendering needs EGL and Mesa;
#    tmux drives the teleop test.
APT_PKGS=(libusb-1.0-0 libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 tmux)
missing=()
for p in "${APT_PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  log "apt-get install ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
    "${missing[@]}" >/dev/null
else
  log 'Debian packages present'
fi

# 2. The venv, reinstalled only when a requirements file changes.
if [ ! -x "$VENV/bin/python" ]; then
  log "creating $VENV with $($PY --version)"
  "$PY" -m venv "$VENV"
fi
want="$(cat "$ROOT/requirements.txt" "$ROOT/requirements-test.txt" | sha256sum | cut -c1-64)"
have="$(cat "$VENV/.requirements.sha256" 2>/dev/null || true)"
if [ "$want" != "$have" ]; then
  log 'pip install (pinned requirements; about a minute, 2 GB)'
  # One line per package as it comes, so that a first setup shows progress as it happens.
  "$VENV/bin/python" -m pip install --progress-bar off -r "$ROOT/requirements.txt" \
    -r "$ROOT/requirements-test.txt" 2>&1 | tee "$VENV/pip-install.log" \
    | { grep --line-buffered -E '^(Collecting|Installing collected|Successfully|ERROR)' || true; } \
    | sed -u 's/^\(.\{99\}\).*/\1/' \
    || { log "pip install failed; the whole log is in $VENV/pip-install.log"; exit 1; }
  # The wheels' exported CMake files name the include paths of the machine that built them.
  # Point them at this interpreter's and numpy's, so that rosidl's Python generator builds.
  pyinc="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
  npinc="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
  # (none left to patch on a second install: grep's status 1 is not a failure)
  { grep -rlE '/opt/python/cp311-cp311' "$VENV/share" --include='*.cmake' 2>/dev/null || true; } \
    | while read -r f; do
    sed -i -E "s#/opt/python/cp311-cp311/lib/python3\.11/site-packages/numpy/_core/include#${npinc}#g; \
s#/opt/python/cp311-cp311/include/python3\.11#${pyinc}#g" "$f"
  done
  echo "$want" > "$VENV/.requirements.sha256"
  rm -f "$ROOT/ros2_ws/.build.sha256"
else
  log 'venv up to date'
fi

# 2b. Foxglove's own JavaScript libraries (tools/foxglove: its live-bridge and bag checks), with
#     npm ci from the lock file, again only when the lock file changes. Needs Node 20 or newer.
FOX="$ROOT/tools/foxglove"
node_ok='process.exit(parseInt(process.versions.node) < 20 ? 1 : 0)'
if ! command -v npm >/dev/null 2>&1 || ! node -e "$node_ok"; then
  log 'the Foxglove checks need Node.js 20 or newer, with npm, on PATH; install them first'
  exit 1
fi
want="$(sha256sum < "$FOX/package-lock.json" | cut -c1-64)"
if [ "$want" != "$(cat "$FOX/node_modules/.lock.sha256" 2>/dev/null || true)" ]; then
  log 'npm ci (tools/foxglove: pinned Foxglove decoders and protocol client)'
  (cd "$FOX" && npm ci --no-audit --no-fund --loglevel=error) | sed -u 's/^/  /'
  echo "$want" > "$FOX/node_modules/.lock.sha256"
else
  log 'tools/foxglove node_modules up to date'
fi

# 3. The colcon workspace, rebuilt only when a source file changes.
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" --no-overlay
cd "$ROOT/ros2_ws"
src_hash="$(find src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' -printf '%P %T@ %s\n' \
  | sort | sha256sum | cut -c1-64)"
if [ "$src_hash" != "$(cat .build.sha256 2>/dev/null || true)" ] || [ ! -f install/setup.bash ]; then
  log 'colcon build'
  mkdir -p "$ROOT/ros2_ws/log"
  # Each package's start and end reach the screen as they happen; the rest goes to the log.
  colcon build --symlink-install --event-handlers console_cohesion- summary+ \
    --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" 2>&1 \
    | tee "$ROOT/ros2_ws/log/colcon_build.txt" \
    | { grep --line-buffered -E '^(Starting|Finished|Failed|Summary)' || true; } \
    | sed -u 's/^/  /' || {
    tail -n 40 "$ROOT/ros2_ws/log/colcon_build.txt"
    log "colcon build failed; the whole log is in ros2_ws/log/colcon_build.txt"; exit 1; }
  echo "$src_hash" > .build.sha256
else
  log 'workspace up to date'
fi
log "done. Next: source scripts/env.sh, or run scripts/run_demo.sh / scripts/test.sh"
