"""Shards: N processes of a node kind own disjoint satellites, and the union of their outputs
is the single-process output (``shard: k/N``, ``bellshadow launch --shard k/N``).

The library part checks the partition and the draws; the graph part runs one graph whole and
one as two and as three shard launches (three namespaces, one domain, side by side) and
compares every test, window by window, of every link."""

from __future__ import annotations

import copy
import math
import re
import signal

import numpy as np
import pytest
from rosproc import Inbox, LaunchRun, spin_until, write_graph_config

from bellshadow_msgs.msg import BellTest, BellTestArray, CoincidenceCounts, LinkCountsBatch
from bellshadow_ros import api
from bellshadow_ros.core.config import ConfigError, load_config
from bellshadow_ros.core.earth.stations import station_from_dict
from bellshadow_ros.core.graph.plan import LinkPlanner, share_of
from bellshadow_ros.core.shard import Shard, base_node_name, is_shard_of, shard_node_name
from bellshadow_ros.launcher import node_command
from bellshadow_ros.nodes import common

START = "2026-06-21T00:05:00Z"
#: Two satellites 180 deg apart in one plane: ring_00 passes over NYC while ring_01 passes
#: over NYC's antipode, so each shard has a visible link at the same time.
STATIONS = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
            {"id": "antipode", "latitude_deg": -40.7128, "longitude_deg": 105.994}]
LINKS = [f"ring_0{i}__{st['id']}" for i in (0, 1) for st in STATIONS]
DURATION_S = 330.0


def config(**extra) -> dict:
    cfg = {"seed": 777,
           "time": {"start_utc": START, "time_scale": 10.0, "duration_s": DURATION_S},
           "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 2,
                                            "raan_deg": 197.0, "phase_deg": 12.2,
                                            "epoch_utc": "2026-06-21T00:00:00Z"}]},
           "ground_stations": STATIONS,
           "bell": {"t_acq_s": 1e-3, "n_runs": 30, "n_sigma": 1.0},
           # each link's own topics (the compatibility contract; batched: the runs below)
           "link_emulator": {"test_period_s": 10.0, "data_plane": "per_link"},
           "launch": {"nodes": ["ephemeris", "link_emulator", "bell_test"]}}
    cfg.update(copy.deepcopy(extra))
    return cfg


def test_shard_text_and_names():
    assert Shard.parse("2/3") == Shard(2, 3) and str(Shard.parse(" 1 / 2 ")) == "1/2"
    for bad in ("0/2", "3/2", "1", "a/b", "1/2/3", "", 2):
        with pytest.raises(ValueError, match="shard"):
            Shard.parse(bad)
    assert shard_node_name("bell_test", Shard(2, 3)) == "bell_test_shard2of3"
    assert shard_node_name("bell_test", Shard()) == "bell_test"
    assert base_node_name("/bs1/link_emulator_shard1of2") == "/bs1/link_emulator"
    assert is_shard_of("/link_emulator_shard2of2", "/link_emulator")
    assert is_shard_of("/link_emulator", "/link_emulator")
    assert not is_shard_of("/link_emulator_evil", "/link_emulator")
    assert not is_shard_of("/other_shard1of2", "/link_emulator")


def test_the_geometry_topic_of_a_shard_and_the_subset_of_its_links():
    from bellshadow_ros.core.graph.links import LinkSet
    from bellshadow_ros.nodes.common.names import geometry_shard, topic_link_geometry
    assert topic_link_geometry(Shard(1, 1)) == "links/geometry"
    assert topic_link_geometry(Shard(2, 3)) == "links/geometry/shard2of3"
    assert geometry_shard("/bs1/links/geometry/shard2of3", "/bs1") == Shard(2, 3)
    assert geometry_shard("/links/geometry/shard2of3", "/") == Shard(2, 3)
    for bad in ("/links/geometry", "/links/geometry/shard4of3", "/links/geometry/shard1of1",
                "/links/geometry/shard0of2", "/bs2/links/geometry/shard1of2"):
        assert geometry_shard(bad, "/bs1" if bad.startswith("/bs2") else "/") is None, bad
    n = 4
    links = LinkSet([f"s{i}__nyc" for i in range(n)], [f"s{i}" for i in range(n)], ["nyc"] * n,
                    *(np.arange(n, dtype=float) + k for k in range(10)))
    part = links.subset(np.array([False, True, False, True]))
    assert part.link_ids == ["s1__nyc", "s3__nyc"] and part.end_a == ["s1", "s3"]
    np.testing.assert_array_equal(part.range_m, [2.0, 4.0])
    np.testing.assert_array_equal(part.eta_total, links.eta_total[[1, 3]])


def test_a_bad_shard_in_the_config_names_the_key(tmp_path):
    path = write_graph_config(tmp_path, config(shard="3/2"))
    with pytest.raises(ConfigError, match=r"shard.*k must be 1..N"):
        load_config(path)


def test_the_shards_partition_the_satellites_and_their_links(tmp_path):
    cfg = load_config(write_graph_config(tmp_path, config(
        constellation={"synthetic": [{"kind": "polar_ring", "n_satellites": 7}]})))
    sats = [f"ring_0{i}" for i in range(7)]
    stations = {d["id"]: station_from_dict(d) for d in cfg["ground_stations"]}
    whole = LinkPlanner(cfg["link_emulator"], share=share_of(cfg))
    whole.set_satellites(sats)
    whole.set_stations(stations)
    whole.update()
    for n in (1, 2, 3, 7):
        shares, plans = [], []
        for k in range(1, n + 1):
            share = share_of(dict(cfg, shard=Shard(k, n)))
            shares.append(set(sats) if share is None else share)
            p = LinkPlanner(cfg["link_emulator"], share=share)
            p.set_satellites(sats)
            p.set_stations(stations)
            p.update()
            plans.append(set(p.plan))
        assert set().union(*shares) == set(sats)
        assert sum(len(s) for s in shares) == len(sats)           # disjoint
        assert set().union(*plans) == set(whole.plan)
        assert sum(len(p) for p in plans) == len(whole.plan)
        assert max(len(s) for s in shares) - min(len(s) for s in shares) <= 1   # balanced
    # a satellite_ids share narrowed to the shard
    assert share_of(dict(cfg, shard=Shard(1, 2)), ["ring_00", "ring_01"]) == {"ring_00"}


def test_a_shard_of_the_satellites_draws_their_shadows_exactly(tmp_path):
    cfg = load_config(write_graph_config(tmp_path, config(
        constellation={"synthetic": [{"kind": "polar_ring", "n_satellites": 4}]},
        shadow={"grid_step_deg": 3.0, "reference_station": "nyc"})))
    at = "2026-06-21T00:08:00Z"
    for scenario in ("single_downlink", "double_downlink"):
        whole = {s.satellite_ids[0]: s for s in api.snapshot(cfg, scenario, at)}
        assert len(whole) == 4
        for k in (1, 2):
            owned = Shard(k, 2).satellites(sorted(whole))
            for s in api.snapshot(cfg, scenario, at, satellite_ids=owned):
                w = whole[s.satellite_ids[0]]
                np.testing.assert_array_equal(s.cells, w.cells)
                np.testing.assert_array_equal(s.s_mean, w.s_mean)
                np.testing.assert_array_equal(s.passed, w.passed)


# ---------------------------------------------------------------------- the graph
def _collect(probe, ns):
    tests = {lid: Inbox(probe, BellTest, f"/{ns}/{common.topic_bell(lid)}", common.STREAM)
             for lid in LINKS}
    counts = {lid: Inbox(probe, CoincidenceCounts, f"/{ns}/{common.topic_counts(lid)}",
                         common.STREAM) for lid in LINKS}
    return tests, counts


def _by_key(inbox, key):
    return {key(m): m for m in inbox.msgs}


class _Batched:
    """The batched data plane's tests and windows of shards 1..n in namespace ``ns``, as
    :func:`_collect`'s inboxes would hold them per link (``.msgs``)."""

    def __init__(self, probe, ns, n):
        self.arrays = [Inbox(probe, BellTestArray, f"/{ns}/batches/shard{k}of{n}/bell",
                             common.VERDICTS) for k in range(1, n + 1)]
        self.batches = [Inbox(probe, LinkCountsBatch, f"/{ns}/batches/shard{k}of{n}/counts",
                              common.STREAM) for k in range(1, n + 1)]

    def tests(self, lid) -> list:
        return [t for i in self.arrays for a in i.msgs for t in a.tests if t.link_id == lid]

    def windows(self, lid) -> dict:
        """window index -> its counts, of link ``lid``."""
        out = {}
        for i in self.batches:
            for m in i.msgs:
                for b in m.batches:
                    if b.link_id == lid:
                        per = len(b.counts) // len(b.window_index)
                        for j, k in enumerate(b.window_index):
                            out[int(k)] = list(b.counts[j * per:(j + 1) * per])
        return out


def _same_test(ta, tb, where) -> None:
    """Two runs' BellTests of one link and windows are the same test (their sequence numbers
    are not compared: they count from each run's first window, and the launches start at their
    own moments)."""
    for f in ("s_mean", "s_sigma", "qber", "coincidence_rate_hz"):
        x, y = getattr(ta, f), getattr(tb, f)
        assert x == y or (math.isnan(x) and math.isnan(y)), (*where, f, x, y)
    assert (ta.passed, ta.n_runs) == (tb.passed, tb.n_runs), where


SHARD_COUNTS = (2, 3)


@pytest.fixture(scope="module")
def shard_runs(ros, tmp_path_factory):
    """The single-process run (namespace ``single``) and, for each N of :data:`SHARD_COUNTS`,
    the graph as N shard launches (namespace ``sharded<N>``), all started side by side on the
    session's domain: each namespace waits on its own sim clock, not on the others, so the
    runs take the wall time of one. ``{"single": (launch, inboxes), N: (shard 1's launch,
    shards 2..N's launches, inboxes)}``, once every run with a clock owner has ended."""
    probe = ros
    path = write_graph_config(tmp_path_factory.mktemp("shards"), config())
    inboxes = {ns: _collect(probe, ns) for ns in ["single"] + [f"sharded{n}" for n in SHARD_COUNTS]}
    # and the batched data plane (link_emulator.data_plane) as two shards
    batched_path = write_graph_config(tmp_path_factory.mktemp("batched"), config(
        link_emulator={"test_period_s": 10.0, "data_plane": "batched"}))
    batched = _Batched(probe, "batched2", 2)
    # shards 2..N first: their nodes wait for the sim clock that comes with shard 1's ephemeris
    others = {n: [LaunchRun(path, "--namespace", f"sharded{n}", "--nodes",
                            "link_emulator,bell_test", "--shard", f"{k}/{n}")
                  for k in range(2, n + 1)] for n in SHARD_COUNTS}
    others["batched"] = [LaunchRun(batched_path, "--namespace", "batched2", "--nodes",
                                   "link_emulator,bell_test", "--shard", "2/2")]
    owners = {"single": LaunchRun(path, "--namespace", "single")}
    owners |= {n: LaunchRun(path, "--namespace", f"sharded{n}", "--shard", f"1/{n}")
               for n in SHARD_COUNTS}
    owners["batched"] = LaunchRun(batched_path, "--namespace", "batched2", "--shard", "1/2")
    try:
        assert spin_until(probe, lambda: all(r.proc.poll() is not None
                                             for r in owners.values()), 300), \
            [r.text()[-3000:] for r in owners.values()]
    finally:
        for rs in others.values():      # no clock owner there: they run until stopped
            for r in rs:
                r.proc.send_signal(signal.SIGINT)
        for r in [*owners.values(), *(r for rs in others.values() for r in rs)]:
            r.finish()
    yield {"single": (owners["single"], inboxes["single"]),
           **{n: (owners[n], others[n], inboxes[f"sharded{n}"]) for n in SHARD_COUNTS},
           "batched": (owners["batched"], others["batched"], batched)}


@pytest.mark.parametrize("n", SHARD_COUNTS)
def test_n_shards_on_one_domain_give_the_single_process_run(shard_runs, n):
    """N = 2: one satellite each; N = 3: the third shard owns nothing (and says so)."""
    cmd = node_command("link_emulator", "g.yaml", shard=Shard(2, n))
    assert f"__node:=link_emulator_shard2of{n}" in cmd and f"shard:=2/{n}" in cmd
    assert "__node:=ephemeris" in node_command("ephemeris", "g.yaml", shard=Shard(2, n))

    single_run, single = shard_runs["single"]
    owner, others, sharded = shard_runs[n]
    runs = [single_run, owner, *others]
    assert owner.wait_line(rf"^\[launch\] shard 1/{n}: link_emulator_shard1of{n}, "
                           rf"bell_test_shard1of{n} own satellites 1, {1 + n}, \.\.\.", 1)[0] \
        is not None, owner.text()
    assert runs[0].proc.returncode == 0 and runs[1].proc.returncode == 0, \
        [r.text()[-3000:] for r in runs]
    for k, r in enumerate(others, start=2):
        text = r.text()
        assert f"bell_test_shard{k}of{n}" in text and "refused" not in text, text[-3000:]

    compared_tests = compared_windows = 0
    for lid in LINKS:
        a = _by_key(single[0][lid], lambda m: (m.first_window_index, m.last_window_index))
        b = _by_key(sharded[0][lid], lambda m: (m.first_window_index, m.last_window_index))
        common_keys = sorted(set(a) & set(b))
        for key in common_keys:
            _same_test(a[key], b[key], (lid, key))
            compared_tests += 1
        wa = _by_key(single[1][lid], lambda m: m.window_index)
        wb = _by_key(sharded[1][lid], lambda m: m.window_index)
        for k in sorted(set(wa) & set(wb)):
            assert list(wa[k].counts) == list(wb[k].counts), (lid, k)
            compared_windows += 1
        # no test of the single run is missing from the shards' union between their first
        # and last common test (the two launches start and stop at their own moments)
        if common_keys:
            inner = [key for key in a if common_keys[0] <= key <= common_keys[-1]]
            assert all(key in b for key in inner), (lid, sorted(set(inner) - set(b))[:3])
    visible = [lid for lid in LINKS if single[0][lid].msgs]
    assert {"ring_00__nyc", "ring_01__antipode"} <= set(visible), visible
    assert compared_tests >= 20, compared_tests
    assert compared_windows >= 600, compared_windows


def test_two_batched_shards_give_the_single_process_run(shard_runs):
    """The batched data plane as two shards (each its batches/shard<k>of2/counts and
    .../bell): the single per-link run's tests and windows, link by link."""
    single_run, single = shard_runs["single"]
    owner, others, batched = shard_runs["batched"]
    assert owner.proc.returncode == 0, owner.text()[-3000:]
    assert "refused" not in others[0].text(), others[0].text()[-3000:]
    compared_tests = compared_windows = 0
    for lid in LINKS:
        a = _by_key(single[0][lid], lambda m: (m.first_window_index, m.last_window_index))
        b = {(t.first_window_index, t.last_window_index): t for t in batched.tests(lid)}
        keys = sorted(set(a) & set(b))
        for key in keys:
            _same_test(a[key], b[key], (lid, key))
            compared_tests += 1
        if keys:
            inner = [key for key in a if keys[0] <= key <= keys[-1]]
            assert all(key in b for key in inner), (lid, sorted(set(inner) - set(b))[:3])
        wa = _by_key(single[1][lid], lambda m: m.window_index)
        wb = batched.windows(lid)
        for k in sorted(set(wa) & set(wb)):
            assert list(wa[k].counts) == wb[k], (lid, k)
            compared_windows += 1
    assert compared_tests >= 20, compared_tests
    assert compared_windows >= 600, compared_windows


def _ends_with_the_run_case(tmp_path):
    """``--shard 2/2 --nodes link_emulator,bell_test`` has no clock: its nodes end when the
    clock owner (the ``--shard 1/2`` launch, on the same domain and namespace) announces the
    end of its run, and that launcher with code 0."""
    path = write_graph_config(tmp_path, config(time={"start_utc": START, "time_scale": 10.0,
                                                     "duration_s": 120.0}))
    other = LaunchRun(path, "--namespace", "runend", "--nodes", "link_emulator,bell_test",
                      "--shard", "2/2")
    owner = None
    try:
        assert other.wait_line(r"^\[launch\] no ephemeris here: the nodes end with the run",
                               30)[0] is not None, other.text()
        owner = LaunchRun(path, "--namespace", "runend", "--shard", "1/2")
        assert owner.finish(timeout_s=150) == 0, owner.text()[-3000:]
        # the clock owner's graph ends with its run: by its ephemeris's exit, or by one of its
        # own nodes ending with the run the ephemeris announced (whichever exit the launcher
        # handles first: that order is the machine's load)
        assert re.search(r"^\[launch\] (ephemeris finished its sim duration|(link_emulator|"
                         r"bell_test) ended with the run \(the run ended at sim "
                         r"2026-06-21T00:07:00\.\d{3}Z \(the clock owner announced its end\)\))",
                         owner.text(), re.M), owner.text()[-3000:]
        # within 30 s of the clock owner's end (a bound on the wait, not a measurement)
        code = other.finish(timeout_s=30)
    finally:
        for r in (other, owner):
            if r is not None and r.proc.poll() is None:
                r.proc.send_signal(signal.SIGINT)
                r.finish()
    text = other.text()
    assert code == 0, text[-3000:]
    # at the sim time the clock owner ended: START + 120 s (to its /clock's resolution)
    m = re.search(r"^\[launch\] (link_emulator|bell_test) ended with the run \(the run ended at "
                  r"sim 2026-06-21T00:07:00\.\d{3}Z \(the clock owner announced its end\)\): "
                  r"stopping the graph \(pid \d+, attempt 1\)$", text, re.M)
    assert m, text[-3000:]
    assert re.search(rf"^\[{m.group(1)}\] .*: the run ended at sim 2026-06-21T00:07:00\.\d{{3}}Z "
                     r"\(the clock owner announced its end\): stopping$", text, re.M), text
    assert "Traceback" not in text and "[FATAL]" not in text, text[-3000:]
    assert "bell_test_shard2of2" in text and "refused" not in text, text[-3000:]


def _clock_falls_silent_case(tmp_path):
    """The clock owner's launcher is killed (SIGKILL) mid-run: its ephemeris is stopped by the
    kernel's parent-death signal and announces no end; the host without it ends once its
    /clock has been silent launcher.CLOCK_SILENCE_S (20 s) after it had run."""
    from bellshadow_ros.launcher import CLOCK_SILENCE_S
    path = write_graph_config(tmp_path, config(time={"start_utc": START, "time_scale": 10.0,
                                                     "duration_s": 0.0}))
    other = LaunchRun(path, "--namespace", "silent", "--nodes", "link_emulator,bell_test",
                      "--shard", "2/2")
    owner = None
    try:
        assert other.wait_line(r"^\[launch\] no ephemeris here", 30)[0] is not None, other.text()
        owner = LaunchRun(path, "--namespace", "silent", "--shard", "1/2")
        # sim time runs on the host without the clock: its link emulator planned ring_01's links
        assert other.wait_line(r"^\[link_emulator\] .*links planned", 90)[0] is not None, \
            (other.text()[-3000:], owner.text()[-3000:])
        owner.proc.kill()
        owner.finish()
        code = other.finish(timeout_s=CLOCK_SILENCE_S + 40)
    finally:
        for r in (other, owner):
            if r is not None and r.proc.poll() is None:
                r.proc.send_signal(signal.SIGINT)
                r.finish()
    text = other.text()
    assert code == 0, text[-3000:]
    assert re.search(r"^\[launch\] (link_emulator|bell_test) ended with the run \(the run ended "
                     r"after sim 2026-06-21T[\d:.]+Z: /clock silent for 20 s \(the clock owner "
                     r"stopped or is unreachable\)\): stopping the graph", text, re.M), text
    assert "Traceback" not in text and "[FATAL]" not in text, text[-3000:]


@pytest.fixture(scope="module")
def shard_hosts(tmp_path_factory):
    """The two shard-host cases below, started together in their own namespaces (``runend``,
    ``silent``) and threads: each waits on its own clock owner, so together they take the wall
    time of the longer. Each case's outcome: None, or what it raised (its failed assertion)."""
    cases = {"ends_with_the_run": _ends_with_the_run_case,
             "clock_falls_silent": _clock_falls_silent_case}
    from rosproc import run_side_by_side
    # each case stops its launches in its finally
    yield run_side_by_side({key: lambda key=key, case=case: case(tmp_path_factory.mktemp(key))
                            for key, case in cases.items()})


def test_a_shard_host_without_the_clock_owner_ends_with_the_clock_owners_run(shard_hosts):
    if shard_hosts["ends_with_the_run"] is not None:
        raise shard_hosts["ends_with_the_run"]


def test_a_shard_host_without_the_clock_owner_ends_when_the_clock_falls_silent(shard_hosts):
    if shard_hosts["clock_falls_silent"] is not None:
        raise shard_hosts["clock_falls_silent"]
