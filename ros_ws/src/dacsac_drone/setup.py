"""Build script for the dacsac_drone ROS 2 (ament_python) package."""

from glob import glob

from setuptools import find_packages, setup

package_name = "dacsac_drone"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="dacsac maintainers",
    maintainer_email="maintainers@dacsac.org",
    description=(
        "MAVLink bridge to a PX4 / ArduPilot autopilot: cmd_vel to velocity setpoints, "
        "telemetry to odom, with a hold/enable, geofence and stale-command safety chain; and a "
        "simulated PX4 / ArduPilot vehicle speaking MAVLink to try it without an autopilot."
    ),
    license="Apache-2.0",
    entry_points={"console_scripts": ["mavlink_bridge = dacsac_drone.mavlink_bridge:main",
                                      "sim_vehicle = dacsac_drone.vehicle:main",
                                      "vehicle_node = dacsac_drone.vehicle_node:main",
                                      "mission_node = dacsac_drone.mission_node:main"]},
)
