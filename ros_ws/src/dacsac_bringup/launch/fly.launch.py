"""Fly a trained policy in the simulator (apt / Docker ROS 2 Jazzy with `ros2 launch`).

    ros2 launch dacsac_bringup fly.launch.py checkpoint:=runs/make-train/checkpoint.pt
    ros2 launch dacsac_bringup fly.launch.py checkpoint:=... world:=env2 namespace:=uav1

Starts one simulator (episodes restart by themselves: auto_reset) and one deterministic policy node
that loads `checkpoint`, with the parameters of dacsac_bringup/config/fly.yaml (or `params_file`).
A real drone replaces the simulator by any driver that speaks the same topics (docs/ros.md).
Discovery stays on this machine unless `discovery:=SUBNET`.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context, *_args, **_kwargs):
    params_file = LaunchConfiguration("params_file").perform(context) or os.path.join(
        get_package_share_directory("dacsac_bringup"), "config", "fly.yaml")
    checkpoint = os.path.abspath(LaunchConfiguration("checkpoint").perform(context))
    world = LaunchConfiguration("world").perform(context)
    ns = LaunchConfiguration("namespace").perform(context)
    sim_params: list = [params_file]
    if world:
        sim_params.append({"world": world})
    return [
        Node(package="uav_sim", executable="sim_node", name="sim_node", namespace=ns, output="screen",
             parameters=sim_params),
        Node(package="dacsac_policy", executable="policy_node", name="policy_node", namespace=ns,
             output="screen", parameters=[params_file, {"checkpoint": checkpoint}]),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("checkpoint", description="trainer checkpoint (.pt) or actor .safetensors"),
        DeclareLaunchArgument("params_file", default_value="", description="default: config/fly.yaml"),
        DeclareLaunchArgument("world", default_value="", description="override the world of fly.yaml"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of both nodes"),
        DeclareLaunchArgument("discovery",
                              default_value=os.environ.get("DACSAC_DISCOVERY_RANGE", "LOCALHOST"),
                              description="ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST (default) or SUBNET"),
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", LaunchConfiguration("discovery")),
        OpaqueFunction(function=_nodes),
    ])
