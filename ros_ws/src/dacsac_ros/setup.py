"""Build script for the dacsac_ros ROS 2 (ament_python) package."""

from setuptools import find_packages, setup

package_name = "dacsac_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="dacsac maintainers",
    maintainer_email="maintainers@dacsac.org",
    description=(
        "What every dacsac ROS 2 node shares: QoS profiles, stamp helpers, the parameter table and "
        "the resilient spin loop."
    ),
    license="Apache-2.0",
)
