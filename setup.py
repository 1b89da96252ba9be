"""bellshadow_ros: an ament_python package (colcon) that also installs with pip.

The interfaces are a package of their own, ``bellshadow_msgs`` (``msg_defs/``, ament_cmake),
that this one depends on (package.xml). colcon stops looking for packages at this directory's
package.xml, so a workspace names ``msg_defs/`` as a base path too (docs/workspace.md):
``colcon build --base-paths src src/bellshadow/msg_defs`` builds bellshadow_msgs into its own
prefix first. In a colcon build (``setup.py install`` or ``develop`` with a build directory)
a bellshadow_msgs found on no AMENT_PREFIX_PATH entry stops the build with an error saying
so, instead of an install whose nodes cannot import their messages. A wheel (pip) never builds
the interfaces: the venv bootstrap builds them with CMake on its own.
"""
import os
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

package_name = "bellshadow_ros"
INTERFACES = "bellshadow_msgs"
INTERFACES_MISSING = (
    f"{package_name}: the interface package {INTERFACES} is in no prefix of AMENT_PREFIX_PATH. "
    "colcon does not look inside this package's folder for msg_defs/: name it as a base path "
    "too, e.g. `colcon build --base-paths src src/bellshadow/msg_defs` (docs/workspace.md), "
    f"or build {INTERFACES} into an underlay first")


def interfaces_found() -> bool:
    """Whether a prefix of AMENT_PREFIX_PATH has bellshadow_msgs in its ament index."""
    return any(os.path.exists(os.path.join(p, "share", "ament_index", "resource_index",
                                           "packages", INTERFACES))
               for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p)


class InstallChecked(install):
    """``setup.py install`` (colcon without --symlink-install): bellshadow_msgs must be there."""

    def run(self):
        if self.root is None and not interfaces_found():   # a wheel stages with --root
            raise SystemExit(INTERFACES_MISSING)
        super().run()


class DevelopChecked(develop):
    """``setup.py develop`` (colcon --symlink-install): bellshadow_msgs must be there."""

    def run(self):
        # colcon passes --build-directory; pip's editable install (the venv bootstrap) does not
        if not self.uninstall and self.build_directory and not interfaces_found():
            raise SystemExit(INTERFACES_MISSING)
        super().run()


setup(
    name=package_name,
    version="0.1.0",
    # bellshadow_station: the ground-station kit (rclpy, numpy, bellshadow_msgs only)
    packages=find_packages(include=[package_name, package_name + ".*", "bellshadow_station"]),
    package_data={package_name + ".core.shadow": ["data/*.npz"],
                  package_name + ".viz": ["data/*.npz"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config",
         glob("config/*.yaml") + glob("config/*.tle") + glob("config/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    # colcon test runs pytest only for a package that names it as a test dependency
    extras_require={"test": ["pytest"]},
    cmdclass={"install": InstallChecked, "develop": DevelopChecked},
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
