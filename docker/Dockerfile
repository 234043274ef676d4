# syntax=docker/dockerfile:1
# dacsac on the official ROS 2 Jazzy image (Ubuntu 24.04, Python 3.12). ROS 2 itself (rclpy, the
# message packages, launch, rosbag2, colcon) comes from apt; PyTorch comes from PyTorch's CPU wheel
# index; everything else from requirements/ with the project's pins. The workspace is built by
# scripts/build_workspace.sh, the script `make setup` runs in CI.
#
#   docker build -f docker/Dockerfile -t dacsac:latest .          # from the repository root
#   docker run --rm -it --network host --ipc host dacsac:latest ros2 launch dacsac_bringup train.launch.py
#   docker compose -f docker/compose.train.yaml up                 # docs/docker.md
#
# ROS_AUTOMATIC_DISCOVERY_RANGE is LOCALHOST in the image, as everywhere in this project; pass
# `-e ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` to reach other machines (docs/ros.md, scale-out).
# CI lints this file (hadolint, `make lint` and tests/test_docker.py); it does not build it.
#
# The tag names the ROS distribution and the Ubuntu release. For a reproducible build pin the
# digest too: FROM ros:jazzy-ros-base-noble@sha256:<digest of `docker pull ros:jazzy-ros-base-noble`>.
FROM ros:jazzy-ros-base-noble

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ARG DEBIAN_FRONTEND=noninteractive
ENV DACSAC_HOME=/opt/dacsac \
    PIP_BREAK_SYSTEM_PACKAGES=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1 \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

# Most of these are in ros-base already; naming them states what the nodes need (the apt twins of
# the ros-jazzy-* wheels in requirements/base.txt, see scripts/image_requirements.py). python3-numpy
# stays apt's: the ROS message extensions are built against it.
# Versions are not pinned (DL3008): packages.ros.org keeps only the newest build of each package, so
# an exact pin fails the build after the next ROS sync. The base image tag (or digest) pins the
# distribution; pin the digest above for a reproducible image.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-pip \
        python3-numpy \
        python3-yaml \
        python3-colcon-common-extensions \
        ros-jazzy-rclpy \
        ros-jazzy-common-interfaces \
        ros-jazzy-std-srvs \
        ros-jazzy-diagnostic-msgs \
        ros-jazzy-domain-coordinator \
        ros-jazzy-ament-package \
        ros-jazzy-rosidl-default-generators \
        ros-jazzy-rosidl-default-runtime \
        ros-jazzy-launch-ros \
        ros-jazzy-ros2launch \
        ros-jazzy-rosbag2 \
        ros-jazzy-rosbag2-storage-mcap \
    && apt-get clean \
    && rm -rf /var/lib/apt/lists/*

# A non-root user with uid 1000 (the usual first user on the host, so that bind mounts stay
# writable); Ubuntu 24.04 images ship a user `ubuntu` with that uid.
ARG DACSAC_UID=1000
RUN if id -u ubuntu >/dev/null 2>&1; then userdel --remove ubuntu; fi \
    && useradd --create-home --uid "${DACSAC_UID}" --shell /bin/bash dacsac \
    && install -d -o dacsac -g dacsac "${DACSAC_HOME}" "${DACSAC_HOME}/ros_ws" "${DACSAC_HOME}/runs"

WORKDIR /opt/dacsac

# Python dependencies, as root into /usr/local. torch first, from PyTorch's CPU index and without
# its dependencies (that index carries only some of their versions); the second install takes
# torch's dependencies and the rest of base.txt from PyPI under constraints.txt. torch==2.13.0 is
# base.txt's pin (tests/test_docker.py checks they agree); the CPU build 2.13.0+cpu satisfies it.
COPY requirements/base.txt requirements/constraints.txt requirements/
COPY scripts/image_requirements.py scripts/
RUN python3 scripts/image_requirements.py requirements/base.txt > /tmp/requirements.txt \
    && python3 scripts/image_requirements.py requirements/constraints.txt > /tmp/constraints.txt \
    && pip3 install --no-cache-dir --no-deps --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
    && pip3 install --no-cache-dir -r /tmp/requirements.txt -c /tmp/constraints.txt \
    && rm -f /tmp/requirements.txt /tmp/constraints.txt

COPY docker/entrypoint.sh /usr/local/bin/dacsac-entrypoint
COPY --chown=dacsac:dacsac scripts/build_workspace.sh scripts/
COPY --chown=dacsac:dacsac ros_ws/src ros_ws/src
COPY --chown=dacsac:dacsac models models

# The same build as CI: scripts/build_workspace.sh (colcon build --symlink-install in ros_ws), then
# an import check of every package, without writing bytecode caches into the image.
# (a numeric USER: runtimes that enforce non-root, e.g. Kubernetes runAsNonRoot, check the number).
USER ${DACSAC_UID}
RUN . /opt/ros/jazzy/setup.bash \
    && scripts/build_workspace.sh \
    && rm -rf ros_ws/log \
    && . ros_ws/install/setup.bash \
    && python3 -B -c "import torch, pybullet, uav_sim.sim_node, dacsac_policy.policy_node, dacsac_trainer.trainer_node, dacsac_drone.mavlink_bridge, dacsac_interfaces.msg"

# No HEALTHCHECK: one image runs the simulator, the policy, the trainer, the MAVLink bridge or a
# shell, and a ROS liveness probe would start a DDS participant every interval. The nodes exit
# non-zero on fatal errors; compose restarts or stops on that (docker/compose.*.yaml).
HEALTHCHECK NONE
ENTRYPOINT ["/usr/local/bin/dacsac-entrypoint"]
CMD ["bash"]
