#!/usr/bin/env bash
# Call /dmp_planner/plan_load, e.g.  scripts/plan_load.sh --goal 1.9 3.6 4.5 1.3 --execute
# Options: --primitive NAME --start X Y Z Q --goal X Y Z Q --execute --time-scale S --empty
#          --json FILE (see --help)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_dmp_planner/lib/excavator_dmp_planner/plan_load" "$@"
