"""A running graph gets hostile messages from another process (this one) and keeps working.

ephemeris, link_emulator, coincidence and bell_test run in their own processes over a real
pass of one satellite above New York City (count level) and Boston (click level).  This
process publishes what a faulty ground station or an attacker on the domain could: each probe
is refused with a log line naming what was wrong, every node stays alive, and the links go on
producing verdicts afterwards.

Two kinds of sender: the probe node ``hostile_probe`` (a node that is no stream's source: its
windows and clicks must never reach a verdict), and a node of this process that takes the
ephemeris' or the link emulator's name (a faulty or impostor source: its messages get every
content check).
"""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time as TimeMsg
from linkgraph import write_config
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, NodeProcess, spin_until, start_probe, stop_probe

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
from bellshadow_msgs.srv import RegisterGroundStation
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.schedule import schedule_from_config
from bellshadow_ros.core.physics.bell import Settings, bell_test
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import links_msg_of_rows, time_msg, time_ns
from bellshadow_ros.nodes.common.windows import clicks_msg, counts_msg

NYC, BOS = "ring_00__nyc", "ring_00__boston"
NODES = ("link_emulator", "coincidence", "bell_test")


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    path = write_config(
        tmp_path_factory.mktemp("hostile"),
        time={"start_utc": "2026-06-21T00:02:00Z", "time_scale": 15.0},
        ground_stations=[{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
                         {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}],
        link_emulator={"test_period_s": 10.0, "click_links": [BOS]})
    procs = {n: NodeProcess(n, path) for n in NODES}
    node = start_probe("hostile_probe")
    g = Graph(node, path, procs, {n: Node(n) for n in ("ephemeris", "link_emulator")})
    try:
        for p in procs.values():
            assert p.wait_for_output("t_acq", 30.0), p.output()
        procs["ephemeris"] = NodeProcess("ephemeris", path)
        # the pass has begun: both links publish verdicts
        assert spin_until(node, lambda: g.tests[NYC].msgs and g.tests[BOS].msgs, 90.0), \
            {n: p.output()[-2000:] for n, p in procs.items()}
        g.pids = {n: p.pid for n, p in procs.items()}
        yield g
    finally:
        for n in g.impostor.values():
            n.destroy_node()
        stop_probe(node)
        for p in procs.values():
            p.stop()


class Graph:
    def __init__(self, node, path, procs, impostor):
        self.node, self.procs, self.impostor = node, procs, impostor
        self.cfg = load_config(path)
        self.schedule = schedule_from_config(self.cfg)
        self.tests = {lid: Inbox(node, BellTest, common.topic_bell(lid), common.STREAM)
                      for lid in (NYC, BOS)}
        self.clock = Inbox(node, Clock, common.TOPIC_CLOCK, common.CLOCK)
        self.pubs = {}

    def pub(self, msg_type, topic, qos=common.STREAM, as_node="ephemeris"):
        """A publisher of a node named as the topic's source (kept for the module)."""
        if topic not in self.pubs:
            self.pubs[topic] = self.impostor[as_node].create_publisher(msg_type, topic, qos)
            spin_until(self.node, lambda: self.pubs[topic].get_subscription_count() > 0, 10.0)
        return self.pubs[topic]

    def intruder(self, msg_type, topic, qos=common.STREAM):
        """A publisher of the probe node, no stream's source (destroy it after the probe)."""
        pub = self.node.create_publisher(msg_type, topic, qos)
        spin_until(self.node, lambda: pub.get_subscription_count() > 0, 10.0)
        return pub

    def now_ns(self) -> int:
        spin_until(self.node, lambda: self.clock.msgs, 10.0)
        return time_ns(self.clock.msgs[-1].clock)

    def expect_refusal(self, proc_name, send, phrase):
        """Send one hostile input; the node logs a refusal naming ``phrase`` and stays alive."""
        p = self.procs[proc_name]
        before = p.output().count("refused")
        send()
        ok = spin_until(self.node, lambda: p.output().count("refused") > before
                        and phrase in p.output().split("refused", before + 1)[-1], 30.0)
        assert ok, f"{phrase!r} not refused by {proc_name}:\n{p.output()[-2000:]}"
        assert p.alive()

    def verdicts_continue(self, lid, n=2, timeout_s=40.0):
        """``n`` more verdicts of ``lid`` arrive."""
        have = len(self.tests[lid].msgs)
        assert spin_until(self.node, lambda: len(self.tests[lid].msgs) >= have + n, timeout_s), \
            {k: p.output()[-1500:] for k, p in self.procs.items()}


def test_a_negative_clock_kills_no_node(graph):
    g = graph
    pub = g.pub(Clock, common.TOPIC_CLOCK, common.CLOCK)
    for _ in range(3):
        pub.publish(Clock(clock=TimeMsg(sec=-1, nanosec=0)))
        spin_until(g.node, lambda: False, 0.2)
    g.verdicts_continue(NYC)
    assert all(p.alive() for p in g.procs.values())


def test_a_satellite_id_that_is_no_topic_token_is_refused(graph):
    """In the link geometry (the link emulator's input) and in the ephemerides (which bell_test
    and coincidence plan their links from)."""
    g = graph
    pub = g.pub(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE)
    msg = links_msg_of_rows([LinkGeometry(link_id="bad sat__nyc", end_a="bad sat", end_b="nyc",
                                          kind=0, visible=True, range_m=6e5, eta_total=0.01)],
                            g.now_ns())
    g.expect_refusal("link_emulator", lambda: pub.publish(msg), "end_a 'bad sat' is not an id")
    pub = g.pub(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)
    msg = Ephemeris(satellites=[SatelliteState(id="ring_00"), SatelliteState(id="bad sat")])
    msg.header.stamp = time_msg(g.now_ns())
    for name in ("coincidence", "bell_test"):
        g.expect_refusal(name, lambda: pub.publish(msg), "satellite 'bad sat' is not an id")
    g.verdicts_continue(NYC)
    g.verdicts_continue(BOS)


def test_satellites_outside_the_configured_constellation_are_refused(graph):
    g = graph
    pub = g.pub(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE)
    msg = links_msg_of_rows([
        LinkGeometry(link_id=f"fake_{i:03d}__nyc", end_a=f"fake_{i:03d}", end_b="nyc", kind=0,
                     visible=True, range_m=6e5, eta_total=0.01) for i in range(300)], g.now_ns())
    g.expect_refusal("link_emulator", lambda: pub.publish(msg), "300 link(s) left out")
    # an ephemeris of other satellites only: refused whole, the links stay planned
    pub = g.pub(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)
    msg = Ephemeris(satellites=[SatelliteState(id=f"fake_{i:03d}") for i in range(300)])
    msg.header.stamp = time_msg(g.now_ns())
    g.expect_refusal("bell_test", lambda: pub.publish(msg), "300 satellite(s) left out")
    for name in NODES:
        assert "link fake_" not in g.procs[name].output()     # no link was planned
    assert "gone" not in g.procs["bell_test"].output()        # none was dropped
    g.verdicts_continue(NYC)


def test_a_geometry_stamp_a_year_ahead_is_refused_and_links_go_on(graph):
    g = graph
    pub = g.pub(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE)
    msg = links_msg_of_rows([LinkGeometry(link_id=NYC, end_a="ring_00", end_b="nyc", kind=0,
                                          visible=True, range_m=6e5, eta_total=0.01)],
                            g.now_ns() + 365 * 86400 * 10**9)
    g.expect_refusal("link_emulator", lambda: pub.publish(msg), "geometry stamp")
    g.verdicts_continue(NYC)
    g.verdicts_continue(BOS)


def test_geometry_of_uneven_columns_or_bad_bytes_is_refused_and_links_go_on(graph):
    g = graph
    pub = g.pub(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE)
    msg = links_msg_of_rows([LinkGeometry(link_id=NYC, end_a="ring_00", end_b="nyc", kind=0,
                                          visible=True, range_m=6e5, eta_total=0.01)],
                            g.now_ns())
    msg.eta_total = array.array("d", [0.01, 0.5])
    g.expect_refusal("link_emulator", lambda: pub.publish(msg),
                     "eta_total has 2 entries, link_id has 1")
    data = serialize_message(msg)
    g.expect_refusal("link_emulator", lambda: pub.publish(data[:40]), "not a LinkGeometryArray")
    g.verdicts_continue(NYC)
    g.verdicts_continue(BOS)


def counts_window(g, k, seq):
    st = Settings(angles_a_deg=(0.0, 45.0), angles_b_deg=(0.0, 45.0, -22.5, 22.5),
                  chsh_a=(0, 1), chsh_b=(2, 3), key_a=(0, 1), key_b=(0, 1))
    table = np.full((2, 4, 2, 2), 5)
    return counts_msg(NYC, "single_downlink", "count", g.schedule.start_ns(k),
                      g.schedule.end_ns(k), k, seq, st, table, 100, 100, 0.0, 1e-9)


def test_windows_far_ahead_or_with_huge_sequence_numbers_are_refused(graph):
    g = graph
    pub = g.pub(CoincidenceCounts, common.topic_counts(NYC), as_node="link_emulator")
    k_now = g.schedule.index_of(g.now_ns())
    period = g.schedule.period_windows
    far = counts_window(g, k_now + 10**6 * period, 10**6)
    g.expect_refusal("bell_test", lambda: pub.publish(far), "window_end_ns")
    huge = counts_window(g, k_now + period, 2**63 - 1)
    g.expect_refusal("bell_test", lambda: pub.publish(huge), "jumps further than window")
    g.verdicts_continue(NYC)
    lost = [t.windows_lost for t in g.tests[NYC].msgs[-2:]]
    assert max(lost) < 1000, lost


def forged_window(g, k, seq):
    """A well-formed counts window of NYC with the correlations of a perfect source (S 2.86)."""
    st = Settings(angles_a_deg=(0.0, 45.0), angles_b_deg=(0.0, 45.0, -22.5, 22.5),
                  chsh_a=(0, 1), chsh_b=(2, 3), key_a=(0, 1), key_b=(0, 1))
    table = np.zeros((2, 4, 2, 2), int)
    for i, a in enumerate(st.angles_a_deg):
        for j, b in enumerate(st.angles_b_deg):
            same = round(50 * (1 - math.cos(math.radians(2 * (a - b)))))
            table[i, j] = [[same // 2, (100 - same) // 2], [(100 - same) // 2, same // 2]]
    return counts_msg(NYC, "single_downlink", "count", g.schedule.start_ns(k),
                      g.schedule.end_ns(k), k, seq, st, table, 100, 100, 0.0, 1e-9), st, table


def test_forged_windows_of_another_node_never_reach_a_verdict(graph):
    g = graph
    k_next = g.schedule.index_of(g.now_ns()) + g.schedule.period_windows
    k_next -= k_next % g.schedule.period_windows          # the next test block
    last_seq = max(m.last_sequence for m in g.tests[NYC].msgs)
    windows = [forged_window(g, k_next + i, last_seq + 1 + i)
               for i in range(g.cfg["bell"]["n_runs"])]
    _, st, _ = windows[0]
    forged = bell_test(np.stack([t for _, _, t in windows]), st, g.cfg["bell"]["n_sigma"])
    assert forged.passed and forged.s_mean > 2.8 and forged.s_sigma < 1e-9   # it would pass
    pub = g.intruder(CoincidenceCounts, common.topic_counts(NYC))
    try:
        g.expect_refusal("bell_test", lambda: [pub.publish(m) for m, _, _ in windows],
                         "/hostile_probe also publish(es) here")
    finally:
        g.node.destroy_publisher(pub)
    g.verdicts_continue(NYC, n=3, timeout_s=60.0)          # the real stream goes on after it
    got = [(t.first_window_index, t.s_mean, t.s_sigma) for t in g.tests[NYC].msgs]
    assert not [x for x in got if x[2] < 1e-9 and abs(x[1] - forged.s_mean) < 1e-9], got


def test_forged_clicks_of_another_node_are_not_paired(graph):
    g = graph
    k = g.schedule.index_of(g.now_ns()) + 1
    msg = clicks_msg(BOS, "b", "boston", g.schedule.start_ns(k), g.schedule.end_ns(k), k, 10**4,
                     2e-3, 0.0, (-22.5, 22.5), [0, 1000], [0, 1], [1, 1])
    pub = g.intruder(DetectorClicks, common.topic_clicks(BOS, "b"))
    try:
        g.expect_refusal("coincidence", lambda: pub.publish(msg),
                         "/hostile_probe also publish(es) here")
    finally:
        g.node.destroy_publisher(pub)
    g.verdicts_continue(BOS, n=2, timeout_s=60.0)


def test_an_empty_station_list_removes_no_configured_station(graph):
    g = graph
    pub = g.pub(GroundStationArray, common.TOPIC_GROUND_STATIONS, common.LATCHED)
    for name in ("link_emulator", "bell_test"):
        g.expect_refusal(name, lambda: pub.publish(GroundStationArray()),
                         "lacks configured station(s)")
    g.verdicts_continue(NYC)
    g.verdicts_continue(BOS)


def test_registrations_cannot_remove_configured_stations_nor_echo_huge_inputs(graph):
    g = graph
    client = g.node.create_client(RegisterGroundStation, common.SERVICE_REGISTER)
    assert client.wait_for_service(timeout_sec=10.0)

    def call(action, station):
        fut = client.call_async(RegisterGroundStation.Request(action=action, station=station))
        assert spin_until(g.node, fut.done, 20.0)
        return fut.result()

    r = call(RegisterGroundStation.Request.LEAVE, GroundStation(id="nyc"))
    assert not r.accepted and "configured" in r.reason
    big = GroundStation(id="philly", latitude_deg=39.95, longitude_deg=-75.17,
                        telescope_radius_m=0.6, detector_efficiency=0.5,
                        setting_angles_deg=[0.0] * 1_000_000)
    r = call(RegisterGroundStation.Request.JOIN, big)
    assert not r.accepted and r.reason.startswith("station.setting_angles_deg")
    assert len(r.reason) <= 250, len(r.reason)
    nan = GroundStation(id="philly", latitude_deg=math.nan, longitude_deg=-75.17)
    r = call(RegisterGroundStation.Request.JOIN, nan)
    assert not r.accepted and "latitude_deg" in r.reason


def test_only_the_registrant_of_a_station_can_remove_it(graph):
    g = graph
    client = g.node.create_client(RegisterGroundStation, common.SERVICE_REGISTER)
    assert client.wait_for_service(timeout_sec=10.0)

    def call(action, token=""):
        st = GroundStation(id="philly", latitude_deg=39.95, longitude_deg=-75.17,
                           telescope_radius_m=0.6, detector_efficiency=0.5)
        fut = client.call_async(RegisterGroundStation.Request(action=action, station=st,
                                                              token=token))
        assert spin_until(g.node, fut.done, 20.0)
        return fut.result()

    joined = call(RegisterGroundStation.Request.JOIN)
    assert joined.accepted and len(joined.token) == 32, joined
    assert g.procs["bell_test"].wait_for_output("link ring_00__philly (", 20.0)
    for wrong in ("", "0" * 32, joined.token[:-1]):
        r = call(RegisterGroundStation.Request.LEAVE, wrong)
        assert not r.accepted and r.reason.startswith("token:"), r.reason
    assert call(RegisterGroundStation.Request.LEAVE, joined.token).accepted
    for name in ("bell_test", "coincidence"):        # the link's state is released
        assert g.procs[name].wait_for_output("link ring_00__philly gone", 20.0), \
            g.procs[name].output()[-1500:]
    assert not call(RegisterGroundStation.Request.LEAVE, joined.token).accepted  # gone


def test_a_burst_of_a_thousand_registrations_gets_every_reply(graph):
    g = graph
    client = g.node.create_client(RegisterGroundStation, common.SERVICE_REGISTER,
                                  qos_profile=common.SERVICE)
    assert client.wait_for_service(timeout_sec=10.0)
    join, leave = RegisterGroundStation.Request.JOIN, RegisterGroundStation.Request.LEAVE

    def station(sid, lat):        # near the south pole: never under the pass of the test
        return GroundStation(id=sid, latitude_deg=lat, longitude_deg=0.0, telescope_radius_m=0.6,
                             detector_efficiency=0.5)

    def burst(requests, timeout_s=120.0):
        futs = [client.call_async(r) for r in requests]
        assert spin_until(g.node, lambda: all(f.done() for f in futs), timeout_s), \
            f"{sum(f.done() for f in futs)} of {len(futs)} replies"
        return [f.result() for f in futs]

    good = [station(f"burst_{i:03d}", -89.0) for i in range(50)]
    bad = [station(f"bad_{i:03d}", 95.0) for i in range(950)]
    replies = burst([RegisterGroundStation.Request(action=join, station=s) for s in good + bad])
    assert all(r.accepted for r in replies[:50]), [r.reason for r in replies[:50]]
    assert all(not r.accepted and r.reason.startswith("station.latitude_deg")
               for r in replies[50:])
    left = burst([RegisterGroundStation.Request(action=leave, station=s, token=r.token)
                  for s, r in zip(good, replies)])
    assert all(r.accepted for r in left), [r.reason for r in left if not r.accepted]
    assert g.procs["bell_test"].wait_for_output("link ring_00__burst_049 gone", 60.0)
    g.verdicts_continue(NYC)


def test_every_node_is_alive_and_both_links_still_give_verdicts(graph):
    g = graph
    g.verdicts_continue(NYC)
    g.verdicts_continue(BOS)
    assert {n: p.pid for n, p in g.procs.items() if p.alive()} == g.pids
