#!/usr/bin/env bash
# Keyboard teleoperation of the machine through the control node (scripts/start_control.sh):
# joint rates or task-space rates (bucket pivot x, y, z and pitch q) on /teleop/command. Needs a
# terminal. Keys: a/d w/s i/k j/l move (swing, boom, stick, bucket; or y, z, x, q in task mode),
# m switches the mode, space stops, +/- and 1..0 set the speed, e is the EMERGENCY STOP (r
# releases it), h shows the keys, q quits.
#
#   scripts/teleop.sh [--mode joint|task] [--scale S] [--hold S] [--rate HZ]
#     --mode    the mode at start (default joint)
#     --scale   the speed scale at start, 0.1 to 1 (default 0.3)
#     --hold    [s] a key drives its axis this long after its last press or auto-repeat (0.6)
#     --rate    [Hz] command rate while keys are held (20)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in -h|--help) sed -n '2,13p' "$0"; exit 0 ;; esac
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_control/lib/excavator_control/teleop" "$@"
