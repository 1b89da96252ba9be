"""bellshadow_ros: an ament_python package (colcon) that also installs with pip."""
from glob import glob

from setuptools import find_packages, setup

package_name = "bellshadow_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, package_name + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config",
         glob("config/*.yaml") + glob("config/*.tle") + glob("config/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="bellshadow maintainers",
    maintainer_email="maintainers@bellshadow.dev",
    description="Bell violation shadows of a satellite constellation as a ROS 2 node graph.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bellshadow = bellshadow_ros.cli:main",
            "ephemeris = bellshadow_ros.nodes.ephemeris_node:main",
            "link_emulator = bellshadow_ros.nodes.link_emulator_node:main",
            "coincidence = bellshadow_ros.nodes.coincidence_node:main",
            "bell_test = bellshadow_ros.nodes.bell_test_node:main",
            "shadow = bellshadow_ros.nodes.shadow_node:main",
            "rerun_recorder = bellshadow_ros.nodes.rerun_recorder_node:main",
            "markers = bellshadow_ros.nodes.markers_node:main",
        ],
    },
)
