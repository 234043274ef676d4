# Source this file (bash or zsh) to use dacsac in the current shell:
#     source env.sh
# It activates .venv (made by `make setup`), points ament/CMake at the PyPI ROS 2 wheels inside
# it, overlays the built workspace (ros_ws/install) and keeps ROS 2 discovery on this host.

if [ -n "${BASH_SOURCE:-}" ]; then _dacsac_root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
elif [ -n "${ZSH_VERSION:-}" ]; then _dacsac_root="$(cd "$(dirname "${(%):-%x}")" && pwd)"
else _dacsac_root="$(pwd)"; fi

if [ ! -x "$_dacsac_root/.venv/bin/python" ]; then
    echo "env.sh: $_dacsac_root/.venv is missing; run 'make setup' first" >&2
    return 1 2>/dev/null || exit 1
fi

# shellcheck disable=SC1091
. "$_dacsac_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"

# DDS discovery stays on this machine unless the user opts in explicitly (docs/ros.md, scale-out):
#     export DACSAC_DISCOVERY_RANGE=SUBNET   before sourcing, to reach simulators on other hosts.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${DACSAC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"

if [ -f "$_dacsac_root/ros_ws/install/local_setup.sh" ]; then
    # colcon's setup scripts read unset variables; relax nounset while they run.
    case $- in *u*) _dacsac_u=1; set +u;; *) _dacsac_u=0;; esac
    COLCON_CURRENT_PREFIX="$_dacsac_root/ros_ws/install" . "$_dacsac_root/ros_ws/install/local_setup.sh"
    [ "$_dacsac_u" = 1 ] && set -u
    unset _dacsac_u
fi
unset _dacsac_root
