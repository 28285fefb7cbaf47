# Sourced by every script: the venv, the ROS environment and the workspace overlay.
#   source scripts/env.sh               # everything
#   source scripts/env.sh --no-overlay  # before the workspace is built (setup.sh)
# ROS_DOMAIN_ID may be set before sourcing; the default keeps this stack off domain 0.
_EXC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_EXC_VENV="$_EXC_ROOT/.venv"
if [ ! -x "$_EXC_VENV/bin/python" ]; then
  echo "env.sh: $_EXC_VENV is missing; run scripts/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
export VIRTUAL_ENV="$_EXC_VENV"
case ":$PATH:" in *":$_EXC_VENV/bin:"*) ;; *) export PATH="$_EXC_VENV/bin:$PATH" ;; esac
# What ros-wheels-bootstrapper would otherwise do by re-executing every Python process.
_EXC_SITE="$(ls -d "$_EXC_VENV"/lib/python3.*/site-packages | head -n 1)"
_EXC_LD="$_EXC_VENV/lib"
for _d in "$_EXC_SITE"/ros_*.libs; do [ -d "$_d" ] && _EXC_LD="$_EXC_LD:$_d"; done
export LD_LIBRARY_PATH="$_EXC_LD${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
case ":${AMENT_PREFIX_PATH:-}:" in *":$_EXC_VENV:"*) ;; *)
  export AMENT_PREFIX_PATH="$_EXC_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
case ":${CMAKE_PREFIX_PATH:-}:" in *":$_EXC_VENV:"*) ;; *)
  export CMAKE_PREFIX_PATH="$_EXC_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac
export ROS_DISTRO=jazzy
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
export PYTHONUNBUFFERED=1
export EXCAVATOR_ROOT="$_EXC_ROOT"
if [ "${1:-}" != "--no-overlay" ]; then
  if [ -f "$_EXC_ROOT/ros2_ws/install/setup.bash" ]; then
    # colcon's setup files read unset variables; relax nounset while sourcing them.
    _exc_u=$(set +o | grep nounset); set +u
    # shellcheck disable=SC1091
    COLCON_CURRENT_PREFIX="$_EXC_ROOT/ros2_ws/install" source "$_EXC_ROOT/ros2_ws/install/local_setup.bash"
    eval "$_exc_u"
  else
    echo "env.sh: the workspace is not built; run scripts/setup.sh" >&2
    return 1 2>/dev/null || exit 1
  fi
fi
unset _EXC_SITE _EXC_LD _d
