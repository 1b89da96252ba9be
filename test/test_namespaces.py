"""Two complete graphs in two namespaces on one domain, side by side: each has its own sim
clock, topics and verdicts, and neither hears the other (`bellshadow launch --namespace`)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, LaunchRun, ended_with_the_run, spin_until, write_graph_config

from bellshadow_msgs.msg import BellTestArray
from bellshadow_ros.launcher import check_namespace, node_command
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import time_ns

START = "2026-06-21T00:05:00Z"
#: Both graphs have the same stations, hence the same link and topic names: only the
#: namespaces keep them apart.
STATIONS = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
            {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}]
NODES = ["ephemeris", "link_emulator", "bell_test"]
LINKS = {"ring_00__nyc", "ring_00__boston"}
DURATION_S = 330.0


def config(seed: int, time_scale: float) -> dict:
    """One satellite passing over NYC and Boston (overhead about 180 sim s after START)."""
    return {"seed": seed,
            "time": {"start_utc": START, "time_scale": time_scale, "duration_s": DURATION_S},
            "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1,
                                             "raan_deg": 197.0, "phase_deg": 12.2,
                                             "epoch_utc": "2026-06-21T00:00:00Z"}]},
            "ground_stations": STATIONS, "launch": {"nodes": NODES}}


def test_namespace_arguments():
    assert check_namespace("bs1") == check_namespace("/bs1/") == "/bs1"
    assert check_namespace("") == check_namespace("/") == "/"
    assert check_namespace("site_a/bs1") == "/site_a/bs1"
    for bad in ("1bs", "bs 1", "bs//1", "bs-1", "~bs"):
        with pytest.raises(ValueError, match="not a ROS namespace"):
            check_namespace(bad)
    cmd = node_command("bell_test", "g.yaml", namespace="/bs1")
    assert cmd[cmd.index("__ns:=/bs1") - 1] == "-r" and "/clock:=clock" in cmd
    assert "__ns:=/" not in " ".join(node_command("bell_test", "g.yaml"))


def test_a_bad_namespace_is_refused_before_anything_starts(tmp_path):
    path = write_graph_config(tmp_path, config(1, 10.0))
    out = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "launch", path,
                          "--namespace", "bs 1"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "--namespace 'bs 1': not a ROS namespace" in out.stderr
    assert "started" not in out.stdout


def test_two_graphs_in_two_namespaces_share_a_domain_without_crosstalk(tmp_path, probe):
    verdicts = {ns: Inbox(probe, BellTestArray, f"/{ns}/{common.TOPIC_BELL_TESTS}",
                          common.RELIABLE) for ns in ("bs1", "bs2")}
    root = Inbox(probe, BellTestArray, "/" + common.TOPIC_BELL_TESTS, common.RELIABLE)
    clocks = {ns: Inbox(probe, Clock, f"/{ns}/clock", common.CLOCK) for ns in ("bs1", "bs2")}
    root_clock = Inbox(probe, Clock, "/clock", common.CLOCK)
    diagnostics = Inbox(probe, DiagnosticArray, common.TOPIC_DIAGNOSTICS, 50)
    runs = {}
    # Different seeds (different verdicts) and clocks at different rates: a graph that heard
    # the other's clock or windows would show it.
    for ns, seed, scale in (("bs1", 1, 10.0), ("bs2", 2, 14.0)):
        d = tmp_path / ns
        d.mkdir()
        runs[ns] = LaunchRun(write_graph_config(d, config(seed, scale)), "--namespace", ns)
    try:
        for ns, run in runs.items():
            i, _ = run.wait_line(rf"^\[launch\] namespace /{ns}: ", 30)
            assert i is not None, run.text()
        assert spin_until(probe, lambda: all(run.proc.poll() is not None
                                             for run in runs.values()), 120), \
            "\n\n".join(r.text() for r in runs.values())
        for ns, run in runs.items():
            assert run.finish() == 0, run.text()
    finally:
        for run in runs.values():
            if run.proc.poll() is None:
                run.proc.terminate()
                run.finish()
    for ns, run in runs.items():
        text = run.text()
        assert ended_with_the_run(text), text
        assert "also publish" not in text and "refused" not in text, text
        assert "Traceback" not in text, text
        # the nodes and their names are in the namespace
        assert re.search(rf"\[bell_test\] .*\[{ns}\.bell_test\]", text), text

    assert not root.msgs and not root_clock.msgs      # nothing at the root
    tests = {}
    for ns in ("bs1", "bs2"):
        msgs = verdicts[ns].msgs
        assert msgs, runs[ns].text()
        tests[ns] = {(t.link_id, t.first_window_index): t for m in msgs for t in m.tests}
        assert {lid for lid, _ in tests[ns]} == LINKS, tests[ns].keys()
        assert all(t.windows_lost == 0 for t in tests[ns].values()), runs[ns].text()
        # each graph's own clock, at its own rate, up to its own end
        stamps = [time_ns(c.clock) for c in clocks[ns].msgs]
        assert stamps == sorted(stamps) and stamps
    # one /diagnostics, each status named with its node's namespace
    names = {st.name.split(": ")[0]: st.hardware_id for m in diagnostics.msgs for st in m.status}
    for ns in ("bs1", "bs2"):
        for node in NODES:
            assert names.get(f"{ns}/{node}") == f"/{ns}/{node}", sorted(names)
    # each graph's own seed: no S value of one graph's tests is among the other's
    values = {ns: {t.s_mean for t in tests[ns].values()} for ns in ("bs1", "bs2")}
    assert values["bs1"] and values["bs2"] and not values["bs1"] & values["bs2"]
