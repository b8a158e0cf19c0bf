# Source this file to use the workspace: `source scripts/env.sh` (bash).
# Activates .venv, makes the ROS 2 wheels (or the system Jazzy) visible to CMake and the ament
# index, and sources the colcon install space unless --no-install is given.
_amph_top=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=/dev/null
source "$_amph_top/.venv/bin/activate"
if [ "$(cat "$_amph_top/.venv/.amph-ros-mode" 2>/dev/null)" != system ]; then
  export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
  # The wheels' pth hook re-executes Python with this set; doing it once here saves that.
  _amph_libs=$(ls -d "$VIRTUAL_ENV"/lib/python3*/site-packages/ros_*.libs 2>/dev/null | paste -sd:)
  export LD_LIBRARY_PATH="$VIRTUAL_ENV/lib${_amph_libs:+:$_amph_libs}${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
fi
# Fast DDS announces every 0.5 s instead of 3 s, so a new process (a `ros2` command, a test)
# sees running nodes within ~0.5 s instead of up to 3 s; a few hundred bytes per period.
export FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-$_amph_top/tools/ros2cli/fastdds_discovery.xml}
mkdir -p "$_amph_top/log"
if [ "${1:-}" != --no-install ] && [ -f "$_amph_top/install/setup.bash" ]; then
  # colcon's setup scripts read unset variables: allow that while sourcing them.
  case $- in *u*) _amph_u=1; set +u;; *) _amph_u=;; esac
  # shellcheck source=/dev/null
  source "$_amph_top/install/setup.bash"
  [ -n "$_amph_u" ] && set -u
fi
export AMPH_DATA="${AMPH_DATA:-$_amph_top/data}"
unset _amph_top _amph_libs _amph_u
