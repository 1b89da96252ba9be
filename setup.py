"""bellshadow_ros: an ament_python package (colcon) that also installs with pip.

In a colcon workspace the interface package ``bellshadow_msgs`` (``msg_defs/``, ament_cmake)
is built here too: colcon stops looking for packages at this directory's package.xml, so it
never finds ``msg_defs/`` on its own. ``setup.py install`` and ``setup.py develop`` (what
colcon runs for an ament_python package, with and without ``--symlink-install``) configure,
build and install ``msg_defs/`` with CMake into the same install prefix, before this package;
the prefix's environment hooks (PYTHONPATH, LD_LIBRARY_PATH, AMENT_PREFIX_PATH) then cover
both. A wheel (pip) never builds them: the venv bootstrap builds them on its own.
"""
import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

package_name = "bellshadow_ros"
HERE = os.path.dirname(os.path.realpath(__file__))


def build_interfaces(prefix: str, build_dir: str) -> None:
    """Configure, build and install msg_defs/ (bellshadow_msgs) into ``prefix``."""
    src = os.path.join(HERE, "msg_defs")
    os.makedirs(build_dir, exist_ok=True)
    print(f"bellshadow_msgs: building {src} into {prefix} (build in {build_dir})", flush=True)
    for cmd in (["cmake", "-S", src, "-B", build_dir, f"-DCMAKE_INSTALL_PREFIX={prefix}",
                 f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
                ["cmake", "--build", build_dir, "-j", str(os.cpu_count() or 1)],
                ["cmake", "--install", build_dir]):
        subprocess.run(cmd, check=True)


class InstallWithInterfaces(install):
    """``setup.py install`` (colcon without --symlink-install): bellshadow_msgs first."""

    def run(self):
        if self.root is None:         # a wheel or an --root staging install: not a workspace
            build_base = self.get_finalized_command("build").build_base
            build_interfaces(os.path.abspath(self.prefix),
                             os.path.join(os.path.abspath(build_base), "bellshadow_msgs"))
        super().run()


class DevelopWithInterfaces(develop):
    """``setup.py develop`` (colcon --symlink-install): bellshadow_msgs first."""

    def run(self):
        # colcon passes --build-directory; pip's editable install (the venv bootstrap) does
        # not, and the bootstrap builds the interfaces on its own
        if not self.uninstall and self.build_directory:
            prefix = self.get_finalized_command("install").prefix
            # colcon runs develop in the package's build directory
            build_interfaces(os.path.abspath(prefix),
                             os.path.join(os.getcwd(), "bellshadow_msgs"))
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
    cmdclass={"install": InstallWithInterfaces, "develop": DevelopWithInterfaces},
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
