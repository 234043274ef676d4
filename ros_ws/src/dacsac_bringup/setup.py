"""Build script for the dacsac_bringup ROS 2 (ament_python) package: launch and parameter files only."""

from glob import glob

from setuptools import setup

package_name = "dacsac_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="dacsac maintainers",
    maintainer_email="maintainers@dacsac.org",
    description=(
        "Launch files and YAML parameter files for the dacsac simulator, policy and trainer nodes "
        "(ros2 launch on apt / Docker ROS 2 Jazzy installs)."
    ),
    license="Apache-2.0",
)
