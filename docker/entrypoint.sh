#!/usr/bin/env bash
# Entry point of the dacsac image: source ROS 2 Jazzy and the built workspace, keep DDS discovery
# on this host unless the caller says otherwise, then run the given command (default: bash) in the
# working directory (the image's WORKDIR /opt/dacsac: relative paths such as models/... resolve there).
#   docker run --rm -it dacsac:latest ros2 run dacsac_policy policy_node --ros-args ...
set -e
# shellcheck disable=SC1091
source /opt/ros/jazzy/setup.bash
# shellcheck disable=SC1091
source "${DACSAC_HOME:-/opt/dacsac}/ros_ws/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$@"
