"""Bad input on the link graph's topics is refused with a diagnostic and a counter; the node
keeps running and other links are unaffected.

This process plays the ephemeris (stations, geometry) and the senders, from nodes named
``ephemeris`` and ``link_emulator`` (the graph uses each stream only from its source node, see
``test_hostile_inputs.py`` for the rest); link_emulator, coincidence and bell_test run in their
own processes (the real link emulator publishes nothing: the geometry shows no link visible)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosproc import NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_msgs.msg import (
    BellTest,
    CoincidenceCounts,
    DetectorClicks,
    Ephemeris,
    GroundStation,
    GroundStationArray,
    LinkGeometry,
    LinkGeometryArray,
    SatelliteState,
)
from bellshadow_ros.core import graph as em
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.earth.stations import GroundStation as Station
from bellshadow_ros.core.physics.bell import bell_test
from bellshadow_ros.core.physics.rates import LinkBudget
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common import (
    STREAM,
    topic_bell,
    topic_clicks,
    topic_counts,
    topic_station_clicks,
)
from bellshadow_ros.nodes.common.convert import links_msg_of_rows
from bellshadow_ros.nodes.common.windows import clicks_msg, counts_msg, counts_table

ANGLES = [0.0, 45.0, -22.5, 22.5]
CONFIG = {
    "seed": 7,
    "time": {"start_utc": "2026-06-21T00:00:00Z"},
    "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1}]},
    "station_defaults": {"setting_angles_deg": ANGLES},
    "ground_stations": [{"id": "nyc", "latitude_deg": 40.7, "longitude_deg": -74.0}],
    "bell": {"t_acq_s": 1e-3, "n_runs": 3, "max_clicks_per_window": 1_000_000},
    # the count-mode link (dc) on its own links/<id>/counts: the per-link inputs these tests
    # forge (batches: test_hostile_batches)
    "link_emulator": {"click_links": ["ring_00__nyc", "ring_00__boston"],
                      "data_plane": "per_link"},
}
STATIONS = [("nyc", 40.7, -74.0), ("boston", 42.4, -71.1), ("dc", 38.9, -77.0)]
NYC, BOS, DC = "ring_00__nyc", "ring_00__boston", "ring_00__dc"


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    path = tmp_path_factory.mktemp("inputs") / "config.yaml"
    path.write_text(yaml.safe_dump(CONFIG))
    procs = {n: NodeProcess(n, str(path)) for n in ("link_emulator", "coincidence", "bell_test")}
    node = start_probe("link_inputs_probe")
    g = Graph(node, load_config(str(path)), procs)
    try:
        g.start()
        yield g
    finally:
        g.as_ephemeris.destroy_node()
        g.as_emulator.destroy_node()
        stop_probe(node)
        for p in procs.values():
            p.stop()


class Graph:
    def __init__(self, node, cfg, procs):
        self.node, self.cfg, self.procs = node, cfg, procs
        self.schedule = em.schedule_from_config(cfg)
        self.phys = em.PhysicsParams.from_config(cfg)
        self.pubs = {}
        self.diags = {}
        self.counts = {lid: [] for lid in (NYC, BOS, DC)}
        self.tests = {lid: [] for lid in (NYC, BOS, DC)}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        for lid in self.counts:
            node.create_subscription(CoincidenceCounts, topic_counts(lid),
                                     self.counts[lid].append, STREAM)
            node.create_subscription(BellTest, topic_bell(lid), self.tests[lid].append, STREAM)
        self.as_ephemeris, self.as_emulator = Node("ephemeris"), Node("link_emulator")
        self.stations_pub = self.as_ephemeris.create_publisher(
            GroundStationArray, common.TOPIC_GROUND_STATIONS, common.LATCHED)
        self.geometry_pub = self.as_ephemeris.create_publisher(
            LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE)
        self.ephemeris_pub = self.as_ephemeris.create_publisher(
            Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)
        self.stations = {sid: Station(sid, lat, lon, setting_angles_deg=tuple(ANGLES))
                         for sid, lat, lon in STATIONS}

    def _on_diag(self, msg):
        for st in msg.status:
            self.diags[st.name] = {kv.key: kv.value for kv in st.values}

    def pub(self, msg_type, topic):
        if topic not in self.pubs:
            self.pubs[topic] = self.as_emulator.create_publisher(msg_type, topic, STREAM)
        return self.pubs[topic]

    def start(self):
        msg = GroundStationArray(stations=[GroundStation(
            id=s.id, latitude_deg=s.latitude_deg, longitude_deg=s.longitude_deg,
            telescope_radius_m=0.6, detector_efficiency=0.5, background_rate_hz=1e3,
            dark_count_rate_hz=100.0, setting_angles_deg=ANGLES,
            # boston's telescope is this process's "link_emulator" node (its end b's source)
            hardware_in_the_loop=s.id == "boston",
            source_node="/link_emulator" if s.id == "boston" else "")
            for s in self.stations.values()])
        self.stations_pub.publish(msg)
        planned = lambda: all("ring_00__dc" in self.procs[n].output()
                              for n in ("coincidence", "bell_test", "link_emulator"))
        for _ in range(60):                     # geometry is volatile: repeat until heard
            self.publish_geometry()
            if spin_until(self.node, planned, 0.5):
                break
        assert planned(), {n: p.output()[-1000:] for n, p in self.procs.items()}
        for lid in (NYC, BOS):
            for end in "ab":
                self.pub(DetectorClicks, topic_clicks(lid, end))
        for lid in (DC,):
            self.pub(CoincidenceCounts, topic_counts(lid))
        assert spin_until(self.node, lambda: all(p.get_subscription_count() >= 1
                                                 for p in self.pubs.values()), 20.0)

    def publish_geometry(self, nan_link=None, stamp_ns=None, short=None):
        """One geometry sample (every link not visible); ``short``: a column cut by one."""
        msg = links_msg_of_rows([LinkGeometry(
            link_id=f"ring_00__{sid}", end_a="ring_00", end_b=sid, kind=0,
            range_m=math.nan if f"ring_00__{sid}" == nan_link else 6e5, visible=False,
            light_time_s=2e-3, eta_total=0.01) for sid in self.stations],
            stamp_ns or self.schedule.epoch_ns)
        if short:
            setattr(msg, short, getattr(msg, short)[:-1])
        self.geometry_pub.publish(msg)
        # as the ephemeris does with every geometry: bell_test and coincidence plan from it
        eph = Ephemeris(satellites=[SatelliteState(id="ring_00")])
        eph.header.stamp = msg.header.stamp
        self.ephemeris_pub.publish(eph)

    def refused(self, name):
        d = self.diags.get(f"{name}: {name}", {})
        return int(d.get("refused_total", -1))

    def settings(self, sid):
        spec = em.LinkSpec(f"ring_00__{sid}", "single_downlink", "ring_00", (sid,), em.MODE_CLICK)
        return em.settings_for(spec, self.stations)

    def clicks(self, lid, k, seq):
        """Both ends of a good window k of link ``lid``, as the emulator would make them."""
        sid = lid.split("__")[1]
        settings = self.settings(sid)
        wl = em.WindowLink(LinkBudget(0.5, 0.05, 100.0, 1.1e3), 0.0, 2e-3, 0.0, 1e-6)
        w = em.click_window(self.cfg["seed"], lid, k, wl, settings, self.phys)
        t0, t1 = self.schedule.start_ns(k), self.schedule.end_ns(k)
        ends = {"a": clicks_msg(lid, "a", "ring_00", t0, t1, k, seq, 0.0, 0.0,
                                settings.angles_a_deg, *w.a),
                "b": clicks_msg(lid, "b", sid, t0, t1, k, seq, 2e-3, 1e-6,
                                settings.angles_b_deg, *w.b)}
        ref = em.coincide_window(self.cfg["seed"], lid, k, (*w.a, 0.0, 0.0), (*w.b, 2e-3, 1e-6),
                                 settings, self.phys.coincidence_window_s)
        return ends, ref

    def counts_window(self, k, seq, rng):
        settings = self.settings("dc")
        table = rng.poisson(20.0, size=(settings.n_a, settings.n_b, 2, 2))
        t0, t1 = self.schedule.start_ns(k), self.schedule.end_ns(k)
        return counts_msg(DC, "single_downlink", "count", t0, t1, k, seq, settings, table,
                          1000, 1000, 0.001, 1e-9), table, settings

    def expect_refusal(self, proc_name, send, phrase):
        """Send one bad input; the node logs its refusal naming ``phrase`` and stays alive."""
        p = self.procs[proc_name]
        before = p.output().count("refused")
        send()
        ok = spin_until(self.node, lambda: p.output().count("refused") > before
                        and phrase in p.output().split("refused")[-1], 30.0)
        assert ok, f"{phrase!r} not refused:\n{p.output()[-2000:]}"
        assert p.alive()


def test_bad_clicks_are_refused_and_other_links_unaffected(graph):
    g = graph
    ta = g.pub(DetectorClicks, topic_clicks(NYC, "a"))
    tb = g.pub(DetectorClicks, topic_clicks(NYC, "b"))
    seq = iter(range(1000))

    def bad(**change):
        ends, _ = g.clicks(NYC, 3, next(seq))
        m = ends["a"]
        for k, v in change.items():
            setattr(m, k, v)
        return lambda: ta.publish(m)

    ends, _ = g.clicks(NYC, 3, 0)
    n = len(ends["a"].time_tags_ps)
    import array
    g.expect_refusal("coincidence", bad(setting_index=array.array("B", bytes(n - 1))),
                     "array lengths differ")
    t = np.frombuffer(ends["a"].time_tags_ps, dtype=np.int64).copy()
    t[[5, 6]] = t[[6, 5]] + np.array([0, 1000])
    g.expect_refusal("coincidence", bad(time_tags_ps=array.array("q", t.tobytes())), "not sorted")
    t = np.frombuffer(ends["a"].time_tags_ps, dtype=np.int64).copy()
    t[0] = -5
    g.expect_refusal("coincidence", bad(time_tags_ps=array.array("q", t.tobytes())),
                     "negative time tag")
    g.expect_refusal("coincidence", bad(light_time_s=math.nan), "light_time_s is nan")
    g.expect_refusal("coincidence", bad(light_time_rate=math.inf), "light_time_rate is inf")
    g.expect_refusal("coincidence", bad(link_id="ring_99__nowhere"), "ring_99__nowhere")
    g.expect_refusal("coincidence", bad(window_start_ns=g.schedule.start_ns(3) + 7,
                                         window_end_ns=g.schedule.end_ns(3) + 7),
                     "does not match window_index")
    huge = array.array("b", bytes(100_000_000))          # 10^8 outcomes
    g.expect_refusal("coincidence", bad(outcome=huge), "100000000 entries")
    del huge

    # a good window on nyc is paired; then windows from the past are refused
    good, ref = g.clicks(NYC, 10, 50)
    ta.publish(good["a"])
    tb.publish(good["b"])
    assert spin_until(g.node, lambda: g.counts[NYC], 20.0)
    np.testing.assert_array_equal(counts_table(g.counts[NYC][-1]), ref.table)
    old, _ = g.clicks(NYC, 9, 51)
    g.expect_refusal("coincidence", lambda: ta.publish(old["a"]), "window from the past")
    dup, _ = g.clicks(NYC, 10, 52)
    g.expect_refusal("coincidence", lambda: ta.publish(dup["a"]), "window from the past")
    # a later window with an old sequence number: the publisher restarted (reported, accepted)
    again, ref = g.clicks(NYC, 12, 0)
    n_before = len(g.counts[NYC])
    ta.publish(again["a"])
    tb.publish(again["b"])
    assert g.procs["coincidence"].wait_for_output("sequence restarted", 20.0)
    assert spin_until(g.node, lambda: len(g.counts[NYC]) > n_before, 20.0)
    np.testing.assert_array_equal(counts_table(g.counts[NYC][-1]), ref.table)

    # boston, another link, is unaffected: its windows pair as the library says
    pa = g.pub(DetectorClicks, topic_clicks(BOS, "a"))
    pb = g.pub(DetectorClicks, topic_clicks(BOS, "b"))
    refs = []
    for i, k in enumerate((1000, 1001, 1002)):   # a test on the grid (a period's first 3)
        ends, ref = g.clicks(BOS, k, i)
        pa.publish(ends["a"])
        pb.publish(ends["b"])
        refs.append(ref)
    assert spin_until(g.node, lambda: len(g.counts[BOS]) == 3 and g.tests[BOS], 20.0)
    for m, ref in zip(g.counts[BOS], refs):
        np.testing.assert_array_equal(counts_table(m), ref.table)
    # Diagnostics come once a wall second: wait for a report that already counts the restarts.
    assert spin_until(g.node, lambda: g.refused("coincidence") == 10 and int(
        g.diags.get("coincidence: coincidence", {}).get("sequence_restarts", 0)) >= 2,
        10.0), g.diags
    assert int(g.diags["coincidence: coincidence"]["sequence_restarts"]) == 2   # both ends
    assert all(p.alive() for p in g.procs.values())


def test_bad_counts_are_refused_and_other_links_unaffected(graph):
    g = graph
    pub = g.pub(CoincidenceCounts, topic_counts(DC))
    rng = np.random.default_rng(1)
    import array

    def bad(**change):
        m, _, _ = g.counts_window(4, 0, rng)
        for k, v in change.items():
            setattr(m, k, v)
        return lambda: pub.publish(m)

    g.expect_refusal("bell_test", bad(counts=array.array("I", bytes(4 * 15))), "counts has 15")
    g.expect_refusal("bell_test", bad(accidentals_expected=math.nan), "must be finite")
    g.expect_refusal("bell_test", bad(setting_angles_b_deg=[0.0, math.nan, 1.0, 2.0]), "finite")
    g.expect_refusal("bell_test", bad(link_id="ring_77__atlantis"), "ring_77__atlantis")
    g.expect_refusal("bell_test", bad(window_end_ns=g.schedule.end_ns(4) + 1), "acquisition window")
    g.expect_refusal("bell_test", bad(counts=array.array("I", bytes(4 * 2_000_000))),
                     "2000000 counts")

    # three good consecutive windows give a test equal to the library's (tests lie on the
    # schedule's grid: a 1 s test period of 1 ms windows, a test its first n_runs 3 windows)
    tables = []
    for i, k in enumerate((1000, 1001, 1002)):
        m, table, settings = g.counts_window(k, i, rng)     # the stream's first windows
        pub.publish(m)
        tables.append(table)
    assert spin_until(g.node, lambda: g.tests[DC], 20.0)
    t = g.tests[DC][-1]
    ref = bell_test(np.stack(tables), settings, 1.0, 1e-3)
    np.testing.assert_allclose(t.s_per_run, ref.s)
    assert t.passed == bool(ref.passed) and t.first_window_index == 1000

    # a window from the past (at or before one already seen) is refused
    m, _, _ = g.counts_window(1001, 3, rng)
    g.expect_refusal("bell_test", lambda: pub.publish(m), "window from the past")
    m, _, _ = g.counts_window(1002, 2, rng)
    g.expect_refusal("bell_test", lambda: pub.publish(m), "window from the past")
    # a gap in sequence numbers is reported as lost windows, never merged
    m, _, _ = g.counts_window(4001, 10, rng)    # 7 active windows after 1002
    pub.publish(m)
    assert g.procs["bell_test"].wait_for_output("7 window(s) lost", 20.0)
    assert spin_until(g.node, lambda: int(g.diags.get("bell_test: bell_test", {}).get(
        "windows_lost_total", 0)) == 7, 10.0)
    assert all(p.alive() for p in g.procs.values())


def test_every_link_node_reports_rates_refusals_gaps_and_lag(graph):
    g = graph
    names = ("link_emulator", "coincidence", "bell_test")
    # a node reports its rates once it has links (later on a loaded machine): wait, bounded
    assert spin_until(g.node, lambda: all(
        any(k.endswith("_per_s") for k in g.diags.get(f"{n}: {n}", {})) for n in names),
        60.0), g.diags
    for n in names:
        d = g.diags[f"{n}: {n}"]
        assert "lag_behind_sim_time_s" in d and "refused_total" in d and "last_refusal" in d, d
    assert "windows_lost_total" in g.diags["bell_test: bell_test"]
    assert "pending_windows" in g.diags["coincidence: coincidence"]


def test_bad_geometry_is_refused_by_the_emulator(graph):
    g = graph
    g.expect_refusal("link_emulator", lambda: g.publish_geometry(
        nan_link=DC, stamp_ns=g.schedule.epoch_ns + 10**9), "ring_00__dc: non-finite")
    g.expect_refusal("link_emulator", lambda: g.publish_geometry(
        stamp_ns=g.schedule.epoch_ns), "is not after the last")
    g.expect_refusal("link_emulator", lambda: g.publish_geometry(
        stamp_ns=g.schedule.epoch_ns + 2 * 10**9, short="range_m"),
        "range_m has 2 entries, link_id has 3")
    assert spin_until(g.node, lambda: g.refused("link_emulator") >= 3, 10.0), g.diags
    assert all(p.alive() for p in g.procs.values())


def test_a_hardware_stations_clicks_on_its_station_topic_are_paired_and_others_refused(graph):
    """stations/boston/clicks (boston is a hardware station here): a window of its link's end b
    pairs with end a as on links/<link>/clicks/b; one naming another station's link, or the
    satellite's end, is refused, and the coincidence node stays up."""
    g = graph
    station = g.pub(DetectorClicks, topic_station_clicks("boston"))
    assert spin_until(g.node, lambda: station.get_subscription_count() >= 1, 20.0)
    pa = g.pub(DetectorClicks, topic_clicks(BOS, "a"))
    nyc, _ = g.clicks(NYC, 2000, 900)
    g.expect_refusal("coincidence", lambda: station.publish(nyc["b"]),
                     "station boston: link 'ring_00__nyc' end 'b' is not a hardware end")
    ends, ref = g.clicks(BOS, 2000, 3)
    g.expect_refusal("coincidence", lambda: station.publish(ends["a"]),
                     "station boston: link 'ring_00__boston' end 'a' is not a hardware end")
    n_before = len(g.counts[BOS])
    pa.publish(ends["a"])
    station.publish(ends["b"])
    assert spin_until(g.node, lambda: len(g.counts[BOS]) > n_before, 20.0), \
        g.procs["coincidence"].output()[-2000:]
    assert g.counts[BOS][-1].window_index == 2000
    np.testing.assert_array_equal(counts_table(g.counts[BOS][-1]), ref.table)
    assert g.procs["coincidence"].alive()
