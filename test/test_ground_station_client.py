"""The example ground-station client as an external process, in a Python where only the
station kit (bellshadow_station) and the messages import, never bellshadow_ros: it registers a
hardware station, publishes its own clicks, and receives verdicts equal to the library's replay
of its windows. The kit's names, QoS and schedule are the graph's, and docs/station.md's quick
start runs as written."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
from conftest import REPO
from linkgraph import PASS_END_S, Library, write_config
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, NodeProcess, spin_until, start_probe, stop_probe

import bellshadow_station as kit
from bellshadow_msgs.msg import BellTest, CoincidenceCounts
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.earth.stations import station_from_dict
from bellshadow_ros.core.graph.schedule import schedule_from_config
from bellshadow_ros.core.physics.bell import bell_test
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common import STREAM, topic_bell, topic_counts
from bellshadow_ros.nodes.common.convert import GEOMETRY_COLUMNS, time_ns
from bellshadow_ros.nodes.common.windows import counts_table

STATION = dict(id="philly", latitude_deg=39.9526, longitude_deg=-75.1652)
LINK = "ring_00__philly"

#: Runs the example (argv[1:]) with bellshadow_ros refused by an import blocker; exits 3 if
#: anything of bellshadow_ros was imported all the same.
BLOCKED = """
import importlib.abc, runpy, sys
class Refuse(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "bellshadow_ros" or name.startswith("bellshadow_ros."):
            raise ImportError(f"{name}: refused (a station has only the kit and the messages)")
sys.meta_path.insert(0, Refuse())
sys.argv = sys.argv[1:]
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
finally:
    leaked = sorted(m for m in sys.modules if m.split(".")[0] == "bellshadow_ros")
    if leaked:
        print("bellshadow_ros imported:", leaked, flush=True)
        sys.exit(3)
"""


def start_client(log, duration_s: float, *extra) -> subprocess.Popen:
    """The example client as a station team runs it (bellshadow_ros refused: BLOCKED) for
    STATION until sim ``duration_s``, its output to ``log``."""
    return subprocess.Popen(
        [sys.executable, "-c", BLOCKED, os.path.join(REPO, "examples", "ground_station_client.py"),
         "--id", STATION["id"], "--latitude-deg", str(STATION["latitude_deg"]),
         "--longitude-deg", str(STATION["longitude_deg"]), "--background-rate-hz", "1e4",
         "--duration-s", str(duration_s), *extra],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def run_client(probe, procs, clock, path, log, duration_s: float, clients, *extra) -> str:
    """With the link nodes ``procs`` up: start the ephemeris and the client (appended to
    ``clients``), listen until sim ``duration_s``; the client's output once it exited with 0,
    every node still alive."""
    for n, p in procs.items():
        assert p.wait_for_output("t_acq", 30.0), p.output()
    procs["ephemeris"] = NodeProcess("ephemeris", path)
    clients.append(start_client(log, duration_s, *extra))
    end_ns = Library(path).model.start_unix_ns + int(duration_s * 1e9)
    assert spin_until(probe, lambda: clock.msgs and time_ns(clock.msgs[-1].clock) >= end_ns,
                      60.0 + duration_s / 10.0)
    clients[-1].wait(timeout=30)
    log.seek(0)
    out = log.read()
    assert clients[-1].returncode == 0, out
    for p in procs.values():
        assert p.alive(), p.output()[-2000:]
    return out


def tear_down(clients, log, probe, procs) -> None:
    """Kill each client still running (by its pid), close its log, stop the probe and the
    nodes."""
    for client in clients:
        if client.poll() is None:
            client.kill()
            client.wait(timeout=5)
    log.close()
    stop_probe(probe)
    for p in procs.values():
        p.stop()


def test_example_runs_without_bellshadow_ros():
    """The blocker works: the example starts (--help) without bellshadow_ros, and a script
    importing bellshadow_ros fails under it."""
    example = os.path.join(REPO, "examples", "ground_station_client.py")
    r = subprocess.run([sys.executable, "-c", BLOCKED, example, "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "--latitude-deg" in r.stdout, r.stdout + r.stderr
    probe = subprocess.run(
        [sys.executable, "-c", BLOCKED.replace("runpy.run_path(sys.argv[0], run_name=\"__main__\")",
                                               "import bellshadow_ros.core")],
        capture_output=True, text=True, timeout=60)
    assert probe.returncode != 0 and "refused" in probe.stderr, probe.stdout + probe.stderr


def test_kit_names_qos_and_schedule_are_the_graph():
    """What the kit writes once more (it cannot import the graph) equals the graph's."""
    assert (kit.TOPIC_EPHEMERIS, kit.TOPIC_LINK_GEOMETRY, kit.TOPIC_BELL_TESTS,
            kit.SERVICE_REGISTER) == (common.TOPIC_EPHEMERIS, common.TOPIC_LINK_GEOMETRY,
                                      common.TOPIC_BELL_TESTS, common.SERVICE_REGISTER)
    assert kit.topic_clicks(LINK) == common.topic_clicks(LINK, "b")
    assert kit.topic_bell(LINK) == common.topic_bell(LINK)
    assert kit.topic_station_bell("philly") == common.topic_station_bell("philly")
    assert kit.topic_station_clicks("philly") == common.topic_station_clicks("philly")
    assert kit.topic_emulated_clicks(LINK) == common.topic_emulated_clicks(LINK, "b")
    for ns in ("/", "bs1", "/a/b/"):
        assert kit.namespace_args(ns) == common.namespace_args(ns)
    assert (kit.STREAM, kit.RELIABLE, kit.LATCHED, kit.VERDICTS) == (
        common.STREAM, common.RELIABLE, common.LATCHED, common.VERDICTS)
    assert kit.client.GEOMETRY_COLUMNS == GEOMETRY_COLUMNS
    for name in ("link_graph.yaml", "default.yaml"):
        cfg = load_config(os.path.join(REPO, "config", name))
        want = schedule_from_config(cfg)
        got = kit.WindowSchedule.from_values(cfg["time"]["start_utc"], cfg["bell"]["t_acq_s"],
                                             cfg["bell"]["n_runs"],
                                             cfg["link_emulator"]["test_period_s"])
        assert (got.epoch_ns, got.t_acq_ns, got.n_runs, got.period_windows) == \
            (want.epoch_ns, want.t_acq_ns, want.n_runs, want.period_windows)
        for k in (0, 1, 29, 30, 9999, 10000, 10029, 10030, 123457):
            assert got.start_ns(k) == want.start_ns(k) and got.is_active(k) == want.is_active(k)


def test_example_client_registers_publishes_and_gets_correct_verdicts(tmp_path):
    """The per-link contract (--per-link-topics): clicks on links/<link>/clicks/b, verdicts from
    links/<link>/bell (a station on the station topics: the test after this one)."""
    # a third of the pass tests' pace: on a loaded machine the graph keeps up (no geometry gaps)
    path = write_config(tmp_path, time={"start_utc": "2026-06-21T00:01:00Z", "time_scale": 20.0})
    procs = {n: NodeProcess(n, path) for n in ("link_emulator", "coincidence", "bell_test")}
    probe = start_probe("client_probe")
    counts = Inbox(probe, CoincidenceCounts, topic_counts(LINK), STREAM)
    tests = Inbox(probe, BellTest, topic_bell(LINK), STREAM)
    clock = Inbox(probe, Clock, "/clock", common.CLOCK)
    log = open(tmp_path / "client.log", "w+")
    clients = []
    try:
        out = run_client(probe, procs, clock, path, log, PASS_END_S, clients, "--per-link-topics")
        lib = Library(path)
        assert "registered philly" in out and "left the registry: ok" in out
        assert f"pass: {LINK} up at sim" in out, out
        published = int(out.split("done: ")[1].split(" windows published")[0])
        assert procs["link_emulator"].wait_for_output("ring_00__philly", 1.0), \
            procs["link_emulator"].output()[-3000:]
    finally:
        tear_down(clients, log, probe, procs)

    # the client printed the graph's verdicts for its link (the per-link topics it used)
    assert f"link {LINK}: publishing /links/{LINK}/clicks/b" in out, out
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
    # every table pairs a window the station published (its stand-in republished it)
    assert 0 < len({m.window_index for m in counts.msgs}) <= published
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


def test_the_quick_start_runs_as_written(tmp_path):
    """docs/station.md's quick start, as written, against a graph (ephemeris, link_emulator), in
    a Python without bellshadow_ros: it learns the schedule and satellites, joins and leaves."""
    text = open(os.path.join(REPO, "docs", "station.md"), encoding="utf-8").read()
    block = text.split("## Quick start", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    # the kit's module docstring carries the same quick start
    assert textwrap.indent(block, "    ") in kit.__doc__
    script = tmp_path / "quick_start.py"
    script.write_text(block + "print('quick start:', schedule.t_acq_s, station.registered)\n")
    path = write_config(tmp_path, launch={"nodes": ["ephemeris", "link_emulator"]})
    procs = {n: NodeProcess(n, path) for n in ("link_emulator", "ephemeris")}
    try:
        assert procs["link_emulator"].wait_for_output("t_acq", 30.0), \
            procs["link_emulator"].output()
        r = subprocess.run([sys.executable, "-c", BLOCKED, str(script)], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "quick start: 0.001 False" in r.stdout, r.stdout + r.stderr
        eph = procs["ephemeris"]
        assert eph.wait_for_output("station 'philly' left", 5.0), eph.output()[-3000:]
        assert "station 'philly' joined" in eph.output()
    finally:
        for p in procs.values():
            p.stop()


def test_a_station_gets_every_satellites_verdicts_on_its_own_topics(tmp_path):
    """Several satellites pass over a hardware station one after another (a ring of 12, one
    every 8 minutes): the example client publishes its clicks of every link on
    ``stations/philly/clicks`` and reads ``stations/philly/bell``; each verdict there is the
    one bell_test published on the link's own topic, for the links of at least two
    satellites, and the graph's tables of those links are made of the station's clicks."""
    ring = {"kind": "polar_ring", "n_satellites": 12, "altitude_m": 500e3, "raan_deg": 197.0,
            "phase_deg": 12.2, "epoch_utc": "2026-06-21T00:00:00Z"}
    # from 00:04 UTC: ring_00 is above 20 deg from 80 to 370 s, ring_11 from 550 to 840 s
    end_s = 900.0
    path = write_config(tmp_path, time={"start_utc": "2026-06-21T00:04:00Z", "time_scale": 20.0},
                        constellation={"synthetic": [ring]})
    sats = [f"ring_{i:02d}" for i in range(12)]
    links = [kit.link_id(s, STATION["id"]) for s in sats]
    procs = {n: NodeProcess(n, path) for n in ("link_emulator", "coincidence", "bell_test")}
    probe = start_probe("station_probe")
    mine = Inbox(probe, BellTest, kit.topic_station_bell(STATION["id"]), common.VERDICTS)
    per_link = {lid: Inbox(probe, BellTest, topic_bell(lid), common.VERDICTS) for lid in links}
    counts = {lid: Inbox(probe, CoincidenceCounts, topic_counts(lid), STREAM) for lid in links}
    clock = Inbox(probe, Clock, "/clock", common.CLOCK)
    log = open(tmp_path / "client.log", "w+")
    clients = []
    try:
        out = run_client(probe, procs, clock, path, log, end_s, clients)
        # both topics get each test from the same publish call: wait (bounded) for both
        spin_until(probe, lambda: len(mine.msgs) == sum(len(i.msgs) for i in per_link.values()),
                   10.0)
    finally:
        tear_down(clients, log, probe, procs)

    def key(t):
        return (t.link_id, t.first_window_index, t.last_window_index,
                np.asarray(t.s_per_run, np.float64).tobytes(),
                t.passed)
    assert "stations/philly/clicks" in out and "stations/philly/bell" in out, out
    got = sorted(key(t) for t in mine.msgs)
    want = sorted(key(t) for i in per_link.values() for t in i.msgs)
    assert got == want, (len(got), len(want))
    passed = {t.link_id for t in mine.msgs if t.passed}
    assert len(passed) >= 2, sorted({t.link_id for t in mine.msgs})
    # the tables of those links are the station's clicks paired with the emulated satellite's
    for lid in passed:
        assert counts[lid].msgs and all(m.source == "click" for m in counts[lid].msgs)
    printed = {x.split()[1] for x in out.splitlines() if x.startswith("verdict ")}
    assert passed <= printed, (sorted(passed), sorted(printed))
