"""`bellshadow launch`: nodes in their own processes, logs forwarded, clean stop."""

import os
import re
import signal
import subprocess
import sys
import threading
import time

import psutil
import pytest
import yaml

CONFIG = {
    "time": {"start_utc": "2026-06-21T00:00:00Z", "time_scale": 10.0},
    "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1}]},
    "ground_stations": [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006}],
}


@pytest.fixture
def launched():
    """Make launchers; whatever a test leaves running is stopped by pid afterwards."""
    made = []

    def make(tmp_path, config):
        made.append(Launcher(tmp_path, config))
        return made[-1]
    yield make
    for launcher in made:
        if launcher.proc.poll() is None:
            launcher.proc.send_signal(signal.SIGINT)
            launcher.finish()


class Launcher:
    """`bellshadow launch` in a subprocess; a thread collects its output lines."""

    def __init__(self, tmp_path, config):
        path = tmp_path / "graph.yaml"
        path.write_text(yaml.safe_dump(config))
        self.proc = subprocess.Popen([sys.executable, "-m", "bellshadow_ros.cli", "launch",
                                      str(path)], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def read_until(self, pattern, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            if self.proc.poll() is not None and not self.reader.is_alive():
                return None
            time.sleep(0.05)
        return None

    def finish(self, timeout_s=20):
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(timeout=5)
        return self.proc.returncode


def test_ctrl_c_stops_every_node(tmp_path, launched):
    launcher = launched(tmp_path, CONFIG)
    started = launcher.read_until(r"\[launch\] started ephemeris \(pid (\d+)\)", 30)
    assert started, launcher.lines
    pid = int(started.group(1))
    assert launcher.read_until(r"^\[ephemeris\] .*1 satellites, 1 stations", 30), launcher.lines
    launcher.proc.send_signal(signal.SIGINT)
    assert launcher.finish() == 0, launcher.lines
    assert any("interrupted: stopping the graph" in line for line in launcher.lines)
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE


def test_a_dying_node_is_reported_and_stops_the_graph(tmp_path, launched):
    # restart policy never: a death stops the graph (on-failure, the default, restarts the
    # node: test_faults.py)
    launcher = launched(tmp_path, dict(CONFIG, launch={"restart": "never"}))
    started = launcher.read_until(r"\[launch\] started ephemeris \(pid (\d+)\)", 30)
    assert started, launcher.lines
    assert launcher.read_until(r"^\[ephemeris\] .*satellites", 30), launcher.lines
    os.kill(int(started.group(1)), signal.SIGKILL)
    code = launcher.finish()
    assert code != 0
    assert any("ephemeris died (signal 9): stopping the graph" in line
               for line in launcher.lines), launcher.lines


def test_sim_duration_ends_the_graph_with_code_zero(tmp_path, launched):
    config = dict(CONFIG, time=dict(CONFIG["time"], time_scale=100.0, duration_s=60.0))
    launcher = launched(tmp_path, config)
    assert launcher.finish(timeout_s=60) == 0, launcher.lines
    assert any("ephemeris finished its sim duration" in line for line in launcher.lines)
    assert any("sim duration 60 s reached" in line for line in launcher.lines)


def test_nodes_stop_when_the_launcher_is_killed(tmp_path, launched):
    launcher = launched(tmp_path, CONFIG)
    started = launcher.read_until(r"\[launch\] started ephemeris \(pid (\d+)\)", 30)
    assert started, launcher.lines
    assert launcher.read_until(r"^\[ephemeris\] .*satellites", 30), launcher.lines
    node = psutil.Process(int(started.group(1)))
    launcher.proc.kill()
    launcher.finish()
    # The node was asked to stop by the kernel (parent-death signal); a bounded wait.
    gone, alive = psutil.wait_procs([node], timeout=15)
    assert not alive
