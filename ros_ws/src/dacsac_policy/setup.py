"""Build script for the dacsac_policy ROS 2 (ament_python) package."""

from glob import glob

from setuptools import find_packages, setup

package_name = "dacsac_policy"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: []},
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
        "DAC-SAC networks (self-attention CNN actor and critic), safe weight transport "
        "and the ROS 2 policy node that turns depth images into velocity commands."
    ),
    license="Apache-2.0",
    entry_points={"console_scripts": ["policy_node = dacsac_policy.policy_node:main"]},
)
