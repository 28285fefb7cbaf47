#!/usr/bin/env bash
# Run every test: lint, the pure cores (plain pytest), and the graph (the real processes started
# from these scripts, over DDS). Exits non-zero on any failure.
#   scripts/test.sh            everything (about 2 minutes here)
#   scripts/test.sh -k NAME    pass options on to pytest
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
echo '[test] flake8 (ament_flake8 settings)'
flake8 ros2_ws/src tests bench scripts tools conftest.py
echo '[test] bash -n scripts/*.sh'
for f in scripts/*.sh scripts/lib/*.sh; do bash -n "$f"; done
echo '[test] pytest: cores, then graph'
# Each run gets a domain of its own, so that two runs on one machine do not hear each other.
export ROS_DOMAIN_ID="${TEST_ROS_DOMAIN_ID:-$(( 1 + $$ % 100 ))}"
python -m pytest ros2_ws/src tests "$@"
