#!/usr/bin/env bash
# Place upright cylinders (poles, people) in the running simulator: /mujoco_sim/set_obstacles.
#   scripts/set_obstacles.sh X Y RADIUS HEIGHT [VX VY] [, X Y RADIUS HEIGHT [VX VY]]...
#   scripts/set_obstacles.sh --clear
# base_link, metres and m/s; cylinders separated by commas; the request replaces every obstacle.
# e.g.  scripts/set_obstacles.sh 8 0 0.3 2, 6 -6 0.25 1.8 0 1.4    (a pole and a walker)
# Prints the simulator's answer; exits 1 when it refused (see --help).
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_sim/lib/excavator_sim/set_obstacles" "$@"
