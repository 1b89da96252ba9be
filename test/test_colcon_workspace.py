"""Both packages build in an ordinary ROS 2 workspace with colcon, and the messages import
from the colcon install (colcon from PyPI over the venv's ROS 2 wheels)."""

import os
import shutil
import subprocess
import sys

import pytest
from conftest import REPO

VENV = sys.prefix
IGNORE = shutil.ignore_patterns(".venv", "build", "install", "log", ".git", "__pycache__",
                                "*.egg-info", "out", "*.rrd")


@pytest.mark.skipif(shutil.which("colcon", path=os.path.join(VENV, "bin")) is None,
                    reason="colcon is not installed in this venv")
def test_colcon_builds_both_packages_and_messages_import(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(REPO, src / "bellshadow_ros", ignore=IGNORE)
    shutil.move(str(src / "bellshadow_ros" / "msg_defs"), str(src / "bellshadow_msgs"))
    env = dict(os.environ, AMENT_PREFIX_PATH=VENV, CMAKE_PREFIX_PATH=VENV,
               PATH=os.path.join(VENV, "bin") + os.pathsep + os.environ["PATH"])
    build = subprocess.run(
        [os.path.join(VENV, "bin", "colcon"), "build", "--executor", "sequential",
         "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-4000:] + build.stderr[-4000:]
    for package in ("bellshadow_msgs", "bellshadow_ros"):
        assert f"Finished <<< {package}" in build.stdout

    install = tmp_path / "install"
    site = install / "bellshadow_msgs" / "lib" / "python3.11" / "site-packages"
    assert (site / "bellshadow_msgs" / "msg" / "_bell_shadow.py").exists()
    assert (install / "bellshadow_ros" / "lib" / "bellshadow_ros" / "ephemeris").exists()
    assert (install / "bellshadow_ros" / "share" / "bellshadow_ros" / "package.xml").exists()
    assert (install / "bellshadow_ros" / "share" / "ament_index" / "resource_index" / "packages"
            / "bellshadow_ros").exists()
    code = ("import bellshadow_msgs, sys\n"
            "from bellshadow_msgs.msg import BellShadow, Ephemeris\n"
            "from bellshadow_msgs.srv import RegisterGroundStation\n"
            "from rclpy.serialization import serialize_message, deserialize_message\n"
            "m = Ephemeris(); m.header.frame_id = 'earth'\n"
            "back = deserialize_message(serialize_message(m), Ephemeris)\n"
            "assert back.header.frame_id == 'earth'\n"
            "print(bellshadow_msgs.__file__)\n")
    run_env = dict(env, PYTHONPATH=str(site),
                   LD_LIBRARY_PATH=str(install / "bellshadow_msgs" / "lib") + os.pathsep
                   + os.environ.get("LD_LIBRARY_PATH", ""))
    out = subprocess.run([sys.executable, "-c", code], env=run_env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().startswith(str(site))
