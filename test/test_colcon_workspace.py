"""The workspace steps of docs/workspace.md, as written, on an unmodified copy of the repository
and a station team's own package (``test/data/station_demo``: ament_python, ``<depend>
bellshadow_msgs</depend>``; not C++: ``rclcpp`` is not among the PyPI wheels) beside it.

- rosdep (from PyPI) resolves the page's ``rosdep install`` line against a snapshot of the
  rosdistro keys and the Kilted packages the package.xml files name (``test/data/rosdep``),
  for Ubuntu noble and Debian bookworm, with ``--simulate`` so nothing is installed;
- colcon (from PyPI, the venv's ROS 2 wheels as the underlay standing in for
  ``source /opt/ros/kilted/setup.bash``) lists three packages and builds bellshadow_msgs, each
  into its own prefix, before bellshadow_ros and station_demo; the install is used as a user
  would: ``source install/setup.bash``, import and round-trip the messages, start a node;
- ``colcon test`` runs the page's test subset and ``colcon test-result`` counts it;
- a plain ``colcon build`` (no base path for msg_defs/, no bellshadow_msgs anywhere) stops
  with an error naming the missing package and the argument that finds it.
The build is made once, for the module."""

import os
import re
import shutil
import subprocess
import sys

import pytest
import yaml
from catkin_pkg.package import parse_package
from conftest import REPO

VENV = sys.prefix
DATA = os.path.join(REPO, "test", "data")
PAGE = os.path.join(REPO, "docs", "workspace.md")
IGNORE = shutil.ignore_patterns(".venv", "build", "install", "log", ".git", "__pycache__",
                                "*.egg-info", "out", "*.rrd", ".pytest_cache")
#: The steps of docs/workspace.md (the test checks they are still there, word for word).
CLONE = "mkdir -p ws/src && cd ws/src && git clone <this repo> bellshadow && cd .."
BASE = "--base-paths src src/bellshadow/msg_defs"
ROSDEP = "rosdep install --from-paths src src/bellshadow/msg_defs --ignore-src -y"
PIP = ('pip install "pydantic>=2"', "pip install skyfield skyfield-data rerun-sdk")
BUILD = f"colcon build {BASE} && source install/setup.bash"
TEST = (f"colcon test {BASE} --pytest-args test/test_core_geometry.py "
        "test/test_core_count_sampler.py")
RESULT = "colcon test-result --verbose"
LIST = f"colcon list {BASE}"
#: The underlay: the venv's ROS 2 wheels (AMENT_PREFIX_PATH, CMAKE_PREFIX_PATH, PATH).
UNDERLAY = dict(os.environ, AMENT_PREFIX_PATH=VENV, CMAKE_PREFIX_PATH=VENV,
                PATH=os.path.join(VENV, "bin") + os.pathsep + os.environ["PATH"])


def _page() -> str:
    return open(PAGE, encoding="utf-8").read()


def _steps() -> str:
    """The page's shell block of steps."""
    m = re.search(r"^# In a ROS 2 workspace \(colcon\)\n(.*?)(?:\n## |\Z)", _page(), re.S)
    assert m, "docs/workspace.md has no workspace steps"
    block = re.search(r"```sh\n(.*?)```", m.group(1), re.S)
    assert block, "docs/workspace.md has no shell block of steps"
    return "\n".join(re.sub(r"\s+#.*$", "", line).strip()
                     for line in block.group(1).splitlines())


def test_the_page_has_the_steps_this_test_runs():
    steps = _steps().splitlines()
    for line in (CLONE, ROSDEP, *PIP, BUILD, TEST, RESULT):
        assert line in steps, (line, steps)
    # each ros2 line is marked as needing a full ROS install, with its PyPI equivalent beside it
    page = _page()
    for cmd in ("ros2 launch", "ros2 run", "ros2 bag"):
        assert re.search(rf"`{cmd}[^`]*` *\|[^|\n]*full ROS[^|\n]*\|[^|\n]*`", page), cmd


@pytest.fixture(scope="module")
def clone(tmp_path_factory):
    """``ws/`` with the repository (unmodified, as cloned) and station_demo in ``src/``."""
    ws = tmp_path_factory.mktemp("workspace") / "ws"
    shutil.copytree(REPO, ws / "src" / "bellshadow", ignore=IGNORE)
    shutil.copytree(os.path.join(DATA, "station_demo"), ws / "src" / "station_demo")
    return ws


# ----------------------------------------------------------------------------------- rosdep

@pytest.fixture(scope="module")
def rosdep_env(tmp_path_factory):
    """rosdep's environment: the snapshot's sources and rosdistro index, a private ROS_HOME,
    and its cache made by ``rosdep update`` (all file:// URLs, nothing from the network)."""
    d = tmp_path_factory.mktemp("rosdep")
    (d / "sources.list.d").mkdir()
    (d / "sources.list.d" / "20-bellshadow.list").write_text(
        f"yaml file://{os.path.join(DATA, 'rosdep', 'python.yaml')}\n")
    # no underlay: a machine with no ROS package installed yet (--ignore-src also skips the
    # packages an AMENT_PREFIX_PATH prefix has, and the venv's would then be skipped)
    env = {k: v for k, v in UNDERLAY.items()
           if k not in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH")}
    env.update(ROSDEP_SOURCE_PATH=str(d / "sources.list.d"), ROS_DISTRO="kilted",
               ROS_HOME=str(d / "ros_home"),
               ROSDISTRO_INDEX_URL="file://" + os.path.join(DATA, "rosdep", "index-v4.yaml"))
    r = subprocess.run(["rosdep", "update"], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and 'Add distro "kilted"' in r.stdout, r.stdout + r.stderr
    return env


def _rosdep(line, cwd, env, os_name):
    return subprocess.run(["bash", "-c", line], cwd=cwd, capture_output=True, text=True,
                          env=dict(env, ROS_OS_OVERRIDE=os_name), timeout=300)


@pytest.mark.parametrize("os_name", ["ubuntu:24.04:noble", "debian:12:bookworm"])
def test_rosdep_resolves_both_packages(clone, rosdep_env, os_name):
    r = _rosdep(ROSDEP + " --simulate", clone, rosdep_env, os_name)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Cannot locate" not in r.stdout + r.stderr
    # the keys of both package.xml files (and the downstream package's), every one resolved
    keys = _rosdep(ROSDEP.replace("install", "keys").replace(" -y", ""), clone, rosdep_env,
                   os_name)
    assert keys.returncode == 0, keys.stderr
    keys = set(keys.stdout.split())
    assert {"rclpy", "launch_ros", "rosidl_default_generators", "python3-pydantic"} <= keys
    assert not keys & {"bellshadow_msgs", "bellshadow_ros", "station_demo"}   # from source
    r = _rosdep("rosdep resolve " + " ".join(sorted(keys)), clone, rosdep_env, os_name)
    assert r.returncode == 0, r.stdout + r.stderr
    resolved = dict(re.findall(r"#ROSDEP\[(\S+)\]\n#\w+\n(.+)", r.stdout))
    assert set(resolved) == keys, keys - set(resolved)
    assert resolved["rclpy"] == "ros-kilted-rclpy"
    assert resolved["launch_ros"] == "ros-kilted-launch-ros"
    assert resolved["python3-pydantic"] == "python3-pydantic"
    assert resolved["python3-rosbags-pip"] == "rosbags"


def test_rosdep_with_only_src_cannot_see_the_messages(clone, rosdep_env):
    """Why the page names msg_defs/: rosdep, like colcon, stops at the top-level package.xml."""
    r = _rosdep("rosdep install --from-paths src --ignore-src -y --simulate", clone,
                rosdep_env, "ubuntu:24.04:noble")
    assert r.returncode != 0
    assert "Cannot locate rosdep definition for [bellshadow_msgs]" in r.stdout + r.stderr


def test_pydantic_2_is_stated_and_the_older_distributions_are_named():
    pkg = parse_package(os.path.join(REPO, "package.xml"))
    pydantic = [d for d in pkg.exec_depends if d.name == "python3-pydantic"]
    assert len(pydantic) == 1 and pydantic[0].version_gte == "2.0", pydantic
    assert "bellshadow_msgs" in {d.name for d in pkg.build_depends} & \
        {d.name for d in pkg.exec_depends}
    page = _page()
    assert 'pip install "pydantic>=2"' in _steps()
    assert "1.10" in page and "bookworm" in page and "noble" in page
    # the snapshot says what the distributions give: apt's python3-pydantic, no version
    snapshot = yaml.safe_load(open(os.path.join(DATA, "rosdep", "python.yaml")))
    assert snapshot["python3-pydantic"]["ubuntu"]["*"] == ["python3-pydantic"]


# ------------------------------------------------------------------------------------ colcon

@pytest.fixture(scope="module")
def built(clone):
    """The page's pip and build lines run in ``clone`` (bash), then ``colcon list`` and a
    user's first checks of the install: ``(ws, stdout)``."""
    script = (f"cd {clone} && {PIP[0]} && {PIP[1]} && {BUILD} && {LIST} && python - <<'PY'\n"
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
              # the downstream package's executable, as `ros2 run station_demo describe`
              "install/station_demo/lib/station_demo/describe && "
              # a node from the install, as `ros2 run bellshadow_ros ephemeris` starts it
              # (it ends by itself after 1 s of sim time; the timeout only bounds the wait;
              # alone, it starts the clock at once instead of waiting time.start_wait_s for
              # the config's other nodes)
              "timeout -s INT 300 install/bellshadow_ros/lib/bellshadow_ros/ephemeris "
              "--ros-args -p config_file:=$PWD/src/bellshadow/config/link_graph.yaml "
              "-p time.duration_s:=1.0 -p time.start_wait_s:=0.0; echo ephemeris exited $?")
    out = subprocess.run(["bash", "-c", script], env=UNDERLAY, capture_output=True, text=True,
                         timeout=1800)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-4000:]
    return clone, out.stdout, out.stderr


def test_colcon_lists_three_packages_and_builds_the_messages_first(built):
    ws, out, err = built
    listed = re.findall(r"^(\w+)\t(\S+)\t\((ros\.\w+)\)$", out, re.M)
    assert listed == [("bellshadow_msgs", "src/bellshadow/msg_defs", "ros.ament_cmake"),
                      ("bellshadow_ros", "src/bellshadow", "ros.ament_python"),
                      ("station_demo", "src/station_demo", "ros.ament_python")], out[-3000:]
    order = re.findall(r"^(Starting >>>|Finished <<<) (\w+)", out, re.M)
    assert order == [(step, pkg) for pkg in ("bellshadow_msgs", "bellshadow_ros",
                                             "station_demo")
                     for step in ("Starting >>>", "Finished <<<")], order
    # each package in its own prefix; the messages from the workspace, not the venv
    lines = dict(line.split(" ", 1) for line in out.splitlines()
                 if line.split(" ", 1)[0] in ("msgs", "share", "ros"))
    msgs = ws / "install" / "bellshadow_msgs"
    assert lines["msgs"].startswith(str(msgs)), lines
    assert lines["share"] == str(msgs / "share" / "bellshadow_msgs"), lines
    assert lines["ros"].startswith(str(ws / "install" / "bellshadow_ros")), lines
    assert not (ws / "install" / "bellshadow_ros" / "share" / "bellshadow_msgs").exists()
    assert (ws / "install" / "bellshadow_ros" / "lib" / "bellshadow_ros" / "ephemeris").exists()
    assert (ws / "install" / "bellshadow_ros" / "share" / "bellshadow_ros" / "package.xml"
            ).exists()
    # the downstream package ran with the workspace's messages, and so did the node
    assert "station ottawa 45.42 -75.70 70.0" in out, out[-3000:]
    assert "ephemeris exited 0" in out and "sim start" in out + err, out[-3000:] + err[-3000:]


def test_colcon_test_runs_the_package_tests_and_test_result_counts_them(built):
    ws, _, _ = built
    out = subprocess.run(["bash", "-c", f"cd {ws} && source install/setup.bash && {TEST} && "
                          f"{RESULT}"], env=UNDERLAY, capture_output=True, text=True,
                         timeout=1200)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-4000:]
    m = re.search(r"^Summary: (\d+) tests, (\d+) errors, (\d+) failures, (\d+) skipped$",
                  out.stdout, re.M)
    assert m, out.stdout[-3000:]
    tests, errors, failures, skipped = map(int, m.groups())
    assert tests > 0 and errors == failures == skipped == 0, m.group(0)
    assert (ws / "build" / "bellshadow_ros" / "pytest.xml").exists()


def test_a_plain_colcon_build_names_what_is_missing(tmp_path):
    """No msg_defs/ base path and no bellshadow_msgs in the underlay: the build stops, saying
    which package is missing and the argument that finds it (not an install whose nodes
    cannot import their messages)."""
    ws = tmp_path / "ws"
    shutil.copytree(REPO, ws / "src" / "bellshadow", ignore=IGNORE)
    (tmp_path / "empty").mkdir()
    r = subprocess.run(["bash", "-c", "colcon build"], cwd=ws, capture_output=True, text=True,
                       env=dict(UNDERLAY, AMENT_PREFIX_PATH=str(tmp_path / "empty")),
                       timeout=600)
    assert r.returncode != 0
    assert "the interface package bellshadow_msgs is in no prefix of AMENT_PREFIX_PATH" in \
        r.stdout + r.stderr
    assert "colcon build --base-paths src src/bellshadow/msg_defs" in r.stdout + r.stderr
    assert not (ws / "install" / "bellshadow_ros" / "lib" / "bellshadow_ros").exists()
