"""The example ground-station client as an external process: it registers a hardware station,
publishes its own clicks, and receives verdicts equal to the library's replay of its windows."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
from conftest import REPO
from linkgraph import PASS_END_S, Library, write_config
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_msgs.msg import BellTest, CoincidenceCounts
from bellshadow_ros.core.earth.stations import station_from_dict
from bellshadow_ros.core.physics.bell import bell_test
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common import STREAM, topic_bell, topic_counts
from bellshadow_ros.nodes.common.convert import time_ns
from bellshadow_ros.nodes.common.windows import counts_table

STATION = dict(id="philly", latitude_deg=39.9526, longitude_deg=-75.1652)
LINK = "ring_00__philly"


def test_example_client_registers_publishes_and_gets_correct_verdicts(tmp_path):
    path = write_config(tmp_path)
    procs = {n: NodeProcess(n, path) for n in ("link_emulator", "coincidence", "bell_test")}
    probe = start_probe("client_probe")
    counts = Inbox(probe, CoincidenceCounts, topic_counts(LINK), STREAM)
    tests = Inbox(probe, BellTest, topic_bell(LINK), STREAM)
    clock = Inbox(probe, Clock, "/clock", common.CLOCK)
    log = open(tmp_path / "client.log", "w+")
    client = None
    try:
        for n, p in procs.items():
            assert p.wait_for_output("t_acq", 30.0), p.output()
        procs["ephemeris"] = NodeProcess("ephemeris", path)
        client = subprocess.Popen(
            [sys.executable, os.path.join(REPO, "examples", "ground_station_client.py"),
             "--config", path, "--id", STATION["id"],
             "--latitude-deg", str(STATION["latitude_deg"]),
             "--longitude-deg", str(STATION["longitude_deg"]),
             "--background-rate-hz", "1e4", "--duration-s", str(PASS_END_S)],
            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        lib = Library(path)
        end_ns = lib.model.start_unix_ns + int(PASS_END_S * 1e9)
        assert spin_until(probe, lambda: clock.msgs and time_ns(clock.msgs[-1].clock) >= end_ns,
                          60.0)
        client.wait(timeout=30)
        log.seek(0)
        out = log.read()
        assert client.returncode == 0, out
        for n, p in procs.items():
            assert p.alive(), p.output()[-2000:]
        assert "registered philly" in out and "left the registry: ok" in out
        assert procs["link_emulator"].wait_for_output("ring_00__philly", 1.0), \
            procs["link_emulator"].output()[-3000:]
    finally:
        if client is not None and client.poll() is None:
            client.kill()
            client.wait(timeout=5)
        log.close()
        stop_probe(probe)
        for p in procs.values():
            p.stop()

    # the client printed the graph's verdicts for its link
    verdict_lines = [x for x in out.splitlines() if x.startswith(f"verdict {LINK}")]
    heard = {(t.first_window_index, t.last_window_index): t.passed for t in tests.msgs}
    printed = {}
    for line in verdict_lines:
        first, last = line.split(": S")[0].split("windows ")[1].split("-")
        printed[(int(first), int(last))] = "PASS" in line
    assert len(heard) > 10 and sum(heard.values()) > 0
    # the client subscribes to its verdicts when it discovers its link and both listeners stop
    # when the sim clock ends, so a verdict in flight at either edge may reach only one of them;
    # over the span both were listening every verdict must agree
    lo = max(min(first for first, _ in printed), min(first for first, _ in heard))
    hi = min(max(last for _, last in printed), max(last for _, last in heard))
    both = {w for w in set(heard) | set(printed) if lo <= w[0] and w[1] <= hi}
    assert len(both) >= len(heard) - 3, (sorted(printed), sorted(heard))
    mismatch = {w: (printed.get(w), heard.get(w)) for w in both if printed.get(w) != heard.get(w)}
    assert not mismatch, mismatch

    # its tables and verdicts are the library's: its clicks paired with the emulated satellite end
    lib.add_station(station_from_dict(dict(STATION, background_rate_hz=1e4,
                                           dark_count_rate_hz=100.0,
                                           setting_angles_deg=[0.0, 45.0, -22.5, 22.5],
                                           hardware_in_the_loop=True,
                                           source_node="/station_philly")))
    assert all(m.source == "click" for m in counts.msgs)
    for m in counts.msgs[:: max(1, len(counts.msgs) // 100)]:
        np.testing.assert_array_equal(counts_table(m), lib.click_table(LINK, m.window_index).table)
    by_index = {m.window_index: counts_table(m) for m in counts.msgs}
    _, settings = lib.spec(LINK)
    for t in tests.msgs:
        idx = range(t.first_window_index, t.last_window_index + 1)
        if all(k in by_index for k in idx):
            res = bell_test(np.stack([by_index[k] for k in idx]), settings, 1.0, 1e-3)
            np.testing.assert_array_equal(np.asarray(t.s_per_run), res.s)
            assert t.passed == bool(res.passed)
    high = [t for t in tests.msgs if lib.elevation_deg(LINK, t.window_start_ns) >= 60.0]
    assert high and all(t.passed for t in high)
