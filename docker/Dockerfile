# dacsac on the official ROS 2 Jazzy image: the apt ROS install brings the `ros2` CLI, launch and
# rosbag2; the Python dependencies come pinned from requirements/.
#
#   docker build -f docker/Dockerfile -t dacsac .
#   docker run --rm -it --network host dacsac ros2 launch dacsac_bringup train.launch.py
#
# Inside the container ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST, like everywhere else
# in this project; pass `-e ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` to reach other machines.
FROM ros:jazzy-ros-base

ENV DEBIAN_FRONTEND=noninteractive \
    PIP_BREAK_SYSTEM_PACKAGES=1 \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-colcon-common-extensions ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/dacsac
COPY requirements/base.txt requirements/constraints.txt requirements/
# The ROS Python packages come from apt here; install only the non-ROS pins.
RUN grep -vE '^(ros-jazzy-|colcon)' requirements/base.txt > /tmp/req.txt \
    && grep -vE '^(ros-jazzy-|colcon|rclpy|rosidl|ament|catkin)' requirements/constraints.txt > /tmp/con.txt \
    && pip3 install --no-cache-dir --extra-index-url https://download.pytorch.org/whl/cpu \
        -r /tmp/req.txt -c /tmp/con.txt

COPY ros_ws/src ros_ws/src
RUN . /opt/ros/jazzy/setup.sh && cd ros_ws && colcon build --event-handlers console_cohesion-

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
