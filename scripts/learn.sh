#!/usr/bin/env bash
# Call /dmp_planner/learn_from_bag:  scripts/learn.sh BAG NAME [--topic /joint_states]
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
exec "$HERE/../ros2_ws/install/excavator_dmp_planner/lib/excavator_dmp_planner/learn" "$@"
