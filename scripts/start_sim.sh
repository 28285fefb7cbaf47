#!/usr/bin/env bash
# Start the simulator as separate processes: physics with the lasers (mujoco_sim and
# mujoco_lasers, one process: the lasers cast rays in the physics state) and the stereo camera
# (mujoco_stereo). Runs in the foreground until Ctrl-C or SIGTERM.
#
#   scripts/start_sim.sh [--no-stereo] [--no-lasers] [--fast] [--pile [X Y]] [-p NAME:=VALUE ...]
#     --pile [X Y]    a soil pile that the bucket digs, its centre at X, Y [m] in base_link
#                     (default 9.5 -1.5), and the truck bed keeps its load (150 particles; the
#                     bucket starts empty); /sim/soil says where the soil is, in kg; the
#                     boom's stereo pair at 1 Hz (boom_stereo/...), the cab's at 2 Hz
#     --fast          as fast as the machine can (real_time_factor 0); sim time stays exact. A
#                     site asleep at rest (braked, still) runs hundreds of times real time, its
#                     /clock and joint states at 100 Hz of sim time: bound it with
#                     -p real_time_factor:=N where subscribers must keep up
#     -p NAME:=VALUE  a parameter of mujoco_sim (see ros2_ws/src/excavator_sim/config/sim.yaml)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/env.sh"
source "$HERE/lib/procs.sh"
stereo=1; sim_args=(); stereo_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --no-stereo) stereo=0 ;;
    --no-lasers) sim_args+=(-p enable_lasers:=false) ;;
    --fast) sim_args+=(-p real_time_factor:=0.0) ;;
    --pile)
      sim_args+=(-p pile_enabled:=true -p n_particles:=150)
      # The boom pair, looking down at the pile and the bed; both pairs at what the terrain
      # maps use (each render costs about 0.13 s here, and sim time waits for them)
      stereo_args+=(-p boom_rate:=1.0 -p rate:=2.0)
      if [ $# -ge 3 ] && [[ "$2" =~ ^-?[0-9.]+$ ]] && [[ "$3" =~ ^-?[0-9.]+$ ]]; then
        sim_args+=(-p "pile_xy:=[$2, $3]"); shift 2
      elif [ $# -ge 2 ] && [[ "$2" =~ ^-?[0-9.]+$ ]]; then
        echo "start_sim.sh: --pile takes no numbers or two (X Y [m]), got '$2' alone" >&2; exit 2
      fi ;;
    -p) sim_args+=(-p "$2"); shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "start_sim.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
PKG="$(cd "$HERE/../ros2_ws/install/excavator_sim" && pwd)"
CONFIG="$PKG/share/excavator_sim/config/sim.yaml"
procs_start physics "$PKG/lib/excavator_sim/sim_node" --ros-args --params-file "$CONFIG" \
  ${sim_args[@]+"${sim_args[@]}"}
if [ "$stereo" = 1 ]; then
  procs_start stereo "$PKG/lib/excavator_sim/stereo_node" --ros-args --params-file "$CONFIG" \
    ${stereo_args[@]+"${stereo_args[@]}"}
fi
procs_wait
