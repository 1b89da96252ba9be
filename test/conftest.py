"""Test session set-up: an isolated ROS 2 domain, and the fixtures shared by the test modules.

Plain helpers (node processes, probe nodes, ``Inbox``, ``spin_until``, ``free_port``) are in
``rosproc.py``; the link-graph and rerun-recorder scenes in ``linkgraph.py`` and
``rerunscene.py``. Test modules import those, never each other.
"""

import os
import signal

import pytest

from bellshadow_ros.core.procs import session_domain_id

# Every test session runs on one DDS domain on localhost only: the exported ROS_DOMAIN_ID
# (0-101) when one is set, a random one otherwise, so parallel runs rarely hear each other.
# Set before any rclpy import in this process; node processes started by the tests inherit it.
os.environ["ROS_DOMAIN_ID"] = session_domain_id()
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def repo():
    return REPO


def _probe(request):
    """rclpy in this process with one node named after the test module (test_link_graph ->
    link_graph_probe). rosproc is imported here, not at the top, so collecting the tests that
    need no ROS does not import bellshadow_ros.launcher."""
    from rosproc import start_probe, stop_probe
    node = start_probe(request.module.__name__.removeprefix("test_") + "_probe")
    yield node
    stop_probe(node)


@pytest.fixture
def probe(request):
    """A probe node for one test (rclpy initialised and shut down around each test)."""
    yield from _probe(request)


@pytest.fixture(scope="module")
def ros(request):
    """A probe node shared by the tests of one module."""
    yield from _probe(request)


@pytest.fixture
def launched():
    """``launched(tmp_path, cfg, *args)`` starts `bellshadow launch` on ``cfg`` (a
    :class:`rosproc.LaunchRun`); whatever a test leaves running is stopped by pid afterwards."""
    from rosproc import LaunchRun, write_graph_config
    made = []

    def make(tmp_path, cfg, *args):
        made.append(LaunchRun(write_graph_config(tmp_path, cfg), *args))
        return made[-1]
    yield make
    for run in made:
        if run.proc.poll() is None:
            run.proc.send_signal(signal.SIGINT)
            run.finish()


@pytest.fixture(scope="session")
def quick_reproduction(tmp_path_factory):
    """``bellshadow reproduce all --quick`` run once, as a user runs it: the directory of its
    files (every figure's PNG, JSON and, where it has one, .rrd)."""
    import subprocess
    import sys
    out = tmp_path_factory.mktemp("reproduce_quick")
    r = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "reproduce", "all",
                        "--quick", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    (out / "stdout.txt").write_text(r.stdout)
    return out
