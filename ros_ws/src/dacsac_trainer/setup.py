"""Build script for the dacsac_trainer ROS 2 (ament_python) package."""

from glob import glob

from setuptools import find_packages, setup

package_name = "dacsac_trainer"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["config/*.yaml"]},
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
        "DAC-SAC learner (SAC, dual experience buffer pool, delayed learning, TD3 "
        "baseline), training and evaluation commands and the ROS 2 trainer node."
    ),
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "trainer_node = dacsac_trainer.trainer_node:main",
        "dacsac = dacsac_trainer.cli:main",
        "bag_recorder = dacsac_trainer.bags.recorder:node_main",
    ]},
)
