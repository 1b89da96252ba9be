"""The workspace steps of docs/workspace.md, as written, build both packages with a plain ``colcon build``
(colcon from PyPI over the venv's ROS 2 wheels as the underlay), on an unmodified copy of the
repository: colcon stops at the top-level package.xml, and the top-level package builds and
installs ``msg_defs/`` (bellshadow_msgs) itself (setup.py). The install is then used as a
user would: ``source install/setup.bash`` and import, round-trip and look up the messages."""

import os
import re
import shutil
import subprocess
import sys

from conftest import REPO

VENV = sys.prefix
IGNORE = shutil.ignore_patterns(".venv", "build", "install", "log", ".git", "__pycache__",
                                "*.egg-info", "out", "*.rrd")
#: The workspace steps of docs/workspace.md (the test checks they are still there, word for
#: word).
CLONE = "mkdir -p ws/src && cd ws/src && git clone <this repo> bellshadow && cd .."
BUILD = "colcon build && source install/setup.bash"


def _readme_steps() -> str:
    text = open(os.path.join(REPO, "docs", "workspace.md"), encoding="utf-8").read()
    m = re.search(r"^# In a ROS 2 workspace \(colcon\)\n(.*?)(?:\n## |\Z)", text, re.S)
    assert m, "docs/workspace.md has no workspace steps"
    return m.group(1)


def test_the_readme_workspace_steps_build_both_packages(tmp_path):
    steps = _readme_steps()
    assert CLONE in steps and BUILD in steps, steps
    ws = tmp_path / "ws"
    shutil.copytree(REPO, ws / "src" / "bellshadow", ignore=IGNORE)   # the clone, unmodified
    # the underlay: the venv's ROS 2 wheels stand in for `source /opt/ros/kilted/setup.bash`
    env = dict(os.environ, AMENT_PREFIX_PATH=VENV, CMAKE_PREFIX_PATH=VENV,
               PATH=os.path.join(VENV, "bin") + os.pathsep + os.environ["PATH"])
    script = (f"cd {ws} && {BUILD} && python - <<'PY'\n"
              "import bellshadow_msgs, bellshadow_ros\n"
              "from ament_index_python.packages import get_package_share_directory\n"
              "from bellshadow_msgs.msg import BellShadow, Ephemeris\n"
              "from bellshadow_msgs.srv import RegisterGroundStation\n"
              "from rclpy.serialization import serialize_message, deserialize_message\n"
              "m = Ephemeris(); m.header.frame_id = 'earth'\n"
              "back = deserialize_message(serialize_message(m), Ephemeris)\n"
              "assert back.header.frame_id == 'earth'\n"
              "print('msgs', bellshadow_msgs.__file__)\n"
              "print('share', get_package_share_directory('bellshadow_msgs'))\n"
              "print('ros', bellshadow_ros.__file__)\n"
              "PY\n"
              # a node from the install, as `ros2 run bellshadow_ros ephemeris` starts it
              "timeout -s INT 20 install/bellshadow_ros/lib/bellshadow_ros/ephemeris "
              "--ros-args -p config_file:=$PWD/src/bellshadow/config/link_graph.yaml "
              "-p time.duration_s:=1.0; echo ephemeris exited $?")
    out = subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-4000:]
    assert "Finished <<< bellshadow_ros" in out.stdout, out.stdout[-3000:]
    assert "bellshadow_msgs: building" in out.stdout + out.stderr or (
        ws / "build" / "bellshadow_ros" / "build" / "bellshadow_msgs").exists()
    assert "ephemeris exited 0" in out.stdout and "sim start" in out.stdout + out.stderr, \
        out.stdout[-3000:] + out.stderr[-3000:]
    install = ws / "install" / "bellshadow_ros"
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines()
                 if line.split(" ", 1)[0] in ("msgs", "share", "ros"))
    assert lines["msgs"].startswith(str(install)), lines      # from the workspace, not the venv
    assert lines["share"] == str(install / "share" / "bellshadow_msgs"), lines
    assert (install / "share" / "ament_index" / "resource_index" / "packages"
            / "bellshadow_msgs").exists()
    assert (install / "lib" / "bellshadow_ros" / "ephemeris").exists()
    assert (install / "share" / "bellshadow_ros" / "package.xml").exists()
