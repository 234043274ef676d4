#!/usr/bin/env bash
# Build the ROS 2 workspace (ros_ws) the one way this project builds it. Both `make setup` (CI,
# ROS 2 from PyPI in .venv) and docker/Dockerfile (apt ROS 2 Jazzy) run this script, so the image
# is built with the same colcon invocation as CI.
#
# The caller provides the ROS 2 environment: `source env.sh` (the Makefile does that) or
# `source /opt/ros/jazzy/setup.bash` (the Dockerfile does that). Extra arguments go to colcon,
# e.g. scripts/build_workspace.sh --packages-select uav_sim
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

if ! command -v colcon >/dev/null; then
    echo "build_workspace: colcon not found; source env.sh (after make setup) or /opt/ros/jazzy/setup.bash" >&2
    exit 1
fi
if [ -z "${AMENT_PREFIX_PATH:-}" ]; then
    echo "build_workspace: AMENT_PREFIX_PATH is empty; source a ROS 2 Jazzy environment first" >&2
    exit 1
fi

cd "$root/ros_ws"
colcon build --symlink-install --event-handlers console_cohesion- status- "$@"
