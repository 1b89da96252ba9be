"""`bellshadow launch`: nodes in their own processes, logs forwarded, clean stop."""

import os
import re
import signal

import psutil
import pytest
from rosproc import ended_with_the_run

CONFIG = {
    "time": {"start_utc": "2026-06-21T00:00:00Z", "time_scale": 10.0},
    "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1}]},
    "ground_stations": [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006}],
}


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
    assert ended_with_the_run("\n".join(launcher.lines)), launcher.lines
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


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_nodes_start_ends_everything_quietly(tmp_path, launched, sig):
    # The signal comes right after the last node was started: every node is still importing
    # (rclpy, numpy, ...) or in rclpy.init, before its own handlers exist.
    config = dict(CONFIG, launch={"nodes": ["ephemeris", "link_emulator", "bell_test",
                                            "shadow"]})
    launcher = launched(tmp_path, config)
    started = launcher.read_until(r"\[launch\] started shadow \(pid (\d+)\)", 30)
    assert started, launcher.lines
    launcher.proc.send_signal(sig)
    code = launcher.finish(timeout_s=30)
    text = "\n".join(launcher.lines)
    assert code in (0, 130), text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    assert f"[launch] interrupted: stopping the graph ({signal.Signals(sig).name})" in text
    m = re.search(r"^\[launch\] stopped in [\d.]+ s: (.*)$", text, re.M)
    assert m, text
    # every node ended by itself (exit code 0), none had to be killed
    assert m.group(1) == ", ".join(f"{n} exit code 0" for n in config["launch"]["nodes"]), text
