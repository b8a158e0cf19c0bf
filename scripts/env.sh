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
mkdir -p "$_amph_top/log"
if [ "${1:-}" != --no-install ] && [ -f "$_amph_top/install/setup.bash" ]; then
  # shellcheck source=/dev/null
  source "$_amph_top/install/setup.bash"
fi
export AMPH_DATA="${AMPH_DATA:-$_amph_top/data}"
unset _amph_top _amph_libs
