"""Build script for the uav_sim ROS 2 (ament_python) package."""

from glob import glob

from setuptools import find_packages, setup

package_name = "uav_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["worlds/*.yaml"]},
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
        "Corridor worlds, PyBullet physics, depth cameras, the DAC-SAC reward, a "
        "Gymnasium env and the ROS 2 simulator node."
    ),
    license="Apache-2.0",
    entry_points={"console_scripts": ["sim_node = uav_sim.sim_node:main"]},
)
