"""The ephemeris node in its own process, heard and driven from this one."""

import math

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_msgs.msg import Ephemeris, GroundStation, GroundStationArray, LinkGeometryArray
from bellshadow_msgs.srv import RegisterGroundStation
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.ephemeris import EphemerisModel
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import GEOMETRY_COLUMNS, links_msg, time_ns

CONFIG = {
    "time": {"start_utc": "2026-06-21T00:00:00Z", "time_scale": 20.0},
    "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 2}]},
    "ground_stations": [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006}],
    # every link a row, visible or not, so that each sample has rows to compare (the default,
    # only the visible rows, is the 1000-satellite bag's: test_constellation_bag.py)
    "ephemeris": {"rate_hz": 1.0, "geometry_rows": "all"},
    "launch": {"nodes": ["ephemeris"]},       # the graph is the ephemeris and the probes
}


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    path = tmp_path_factory.mktemp("eph") / "config.yaml"
    path.write_text(yaml.safe_dump(CONFIG))
    proc = NodeProcess("ephemeris", str(path))
    node = start_probe("ephemeris_probe")
    yield proc, node, str(path)
    stop_probe(node)
    code = proc.stop()
    assert code == 0, proc.output()


def test_publishes_ephemeris_links_clock_and_serves_registration(graph):
    proc, node, path = graph
    clock = Inbox(node, Clock, "/clock", common.CLOCK)
    eph = Inbox(node, Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)
    links = Inbox(node, LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE)
    stations = Inbox(node, GroundStationArray, common.TOPIC_GROUND_STATIONS, common.LATCHED)
    diags = Inbox(node, DiagnosticArray, "/diagnostics", 10)
    client = node.create_client(RegisterGroundStation, common.SERVICE_REGISTER)

    assert spin_until(node, lambda: len(clock.msgs) >= 3 and eph.msgs and links.msgs
                      and stations.msgs, 30.0), proc.output()
    stamps = [time_ns(m.clock) for m in clock.msgs]
    assert stamps == sorted(stamps) and stamps[-1] > stamps[0]
    assert [s.id for s in stations.msgs[-1].stations] == ["nyc"]

    # The ephemeris equals the library's for the same instant.
    msg = eph.msgs[-1]
    assert msg.header.frame_id == "earth" and [s.id for s in msg.satellites] == ["ring_00",
                                                                                  "ring_01"]
    model = EphemerisModel.from_config(load_config(path))
    state, _ = model.at_unix_ns(time_ns(msg.header.stamp))
    np.testing.assert_allclose([s.position_ecef_m for s in msg.satellites],
                               state.position_ecef_m, atol=1e-6)
    np.testing.assert_allclose([s.velocity_ecef_mps for s in msg.satellites],
                               state.velocity_ecef_mps, atol=1e-9)
    assert msg.satellites[0].altitude_m == pytest.approx(500e3, abs=30e3)
    lmsg = links.msgs[-1]
    assert lmsg.link_id == ["ring_00__nyc", "ring_01__nyc"]
    assert lmsg.satellite_ids == ["ring_00", "ring_01"]
    # the columns are the library's link set at that stamp, bit for bit
    assert lmsg == links_msg(model.at_unix_ns(time_ns(lmsg.header.stamp))[1],
                             time_ns(lmsg.header.stamp), ["ring_00", "ring_01"])
    eta = np.frombuffer(lmsg.eta_total, np.float64)
    np.testing.assert_allclose(eta, np.multiply.reduce([np.frombuffer(
        getattr(lmsg, f"eta_{k}"), np.float64) for k in ("diffraction", "atmosphere",
                                                          "detector")]), rtol=1e-15)
    np.testing.assert_allclose(lmsg.light_time_s, np.asarray(lmsg.range_m) / 299792458.0)
    assert lmsg.visible == [el >= 0.0 for el in lmsg.elevation_rad]

    assert client.wait_for_service(timeout_sec=10.0)

    def call(action, token="", **fields):
        req = RegisterGroundStation.Request(action=action, station=GroundStation(**fields),
                                            token=token)
        future = client.call_async(req)
        assert spin_until(node, future.done, 10.0)
        return future.result()

    good = dict(id="tokyo", latitude_deg=35.6762, longitude_deg=139.6503, height_m=40.0,
                telescope_radius_m=0.6, detector_efficiency=0.5, background_rate_hz=1e3,
                dark_count_rate_hz=100.0, setting_angles_deg=[-22.5, 22.5])
    r = call(RegisterGroundStation.Request.JOIN, **good)
    assert r.accepted and r.reason == "" and r.token
    token = r.token
    assert spin_until(node, lambda: any(
        "ring_00__tokyo" in m.link_id for m in links.msgs[-3:]), 20.0)
    assert spin_until(node, lambda: "tokyo" in [s.id for s in stations.msgs[-1].stations], 10.0)

    bad = dict(good, id="paris", latitude_deg=math.nan)
    r = call(RegisterGroundStation.Request.JOIN, **bad)
    assert not r.accepted and "latitude_deg" in r.reason and "finite" in r.reason
    r = call(RegisterGroundStation.Request.JOIN, **dict(good, id="oslo", longitude_deg=181.0))
    assert not r.accepted and "longitude_deg" in r.reason
    r = call(RegisterGroundStation.Request.JOIN, **good)
    assert not r.accepted and "already registered" in r.reason
    r = call(RegisterGroundStation.Request.JOIN, **dict(good, id="lima",
                                                        setting_probabilities=[0.9, 0.3]))
    assert not r.accepted and "setting_probabilities" in r.reason
    assert proc.alive()

    def refused_count():
        for m in diags.msgs[::-1]:
            for st in m.status:
                if st.name == "ephemeris: ephemeris":
                    return int({kv.key: kv.value for kv in st.values}["registrations_refused"])
        return -1
    assert spin_until(node, lambda: refused_count() == 4, 10.0)

    r = call(RegisterGroundStation.Request.LEAVE, id="tokyo", token=token)
    assert r.accepted
    n_before = len(links.msgs)
    assert spin_until(node, lambda: len(links.msgs) > n_before + 1, 20.0)
    assert "ring_00__tokyo" not in links.msgs[-1].link_id
    assert proc.alive()


def test_a_shard_topic_with_a_reader_gets_only_that_shards_links(graph):
    """A reader of ``links/geometry/shard2of2`` (a link emulator shard's topic) gets the links
    of shard 2/2's satellites only, equal to the whole topic's at the same stamp."""
    proc, node, _ = graph
    whole = Inbox(node, LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE)
    shard = Inbox(node, LinkGeometryArray, "links/geometry/shard2of2", common.RELIABLE)

    def common_stamps():
        return sorted({time_ns(m.header.stamp) for m in whole.msgs}
                      & {time_ns(m.header.stamp) for m in shard.msgs})
    assert spin_until(node, lambda: len(common_stamps()) >= 2, 30.0), proc.output()
    stamp = common_stamps()[-1]
    a = next(m for m in whole.msgs if time_ns(m.header.stamp) == stamp)
    b = next(m for m in shard.msgs if time_ns(m.header.stamp) == stamp)
    assert b.header.frame_id == "earth" and b.satellite_ids == ["ring_01"]
    assert b.link_id == [lid for lid, e in zip(a.link_id, a.end_a)
                         if e == "ring_01"] == ["ring_01__nyc"]
    row = a.link_id.index("ring_01__nyc")     # every column of the shard's row is the whole's
    for name in GEOMETRY_COLUMNS:
        assert list(getattr(b, name)) == [getattr(a, name)[row]], name
    assert "shard 2/2's 1 satellites" in proc.output()
    assert proc.alive()


def test_a_join_asked_again_with_its_own_token_is_accepted_once(graph):
    """A registrant that brings its own token (its JOIN's answer may be lost: a service drops a
    reply whose reader has not matched yet) may ask again: the repeat is accepted with the same
    token, the station joins once; another token for the same id is refused."""
    proc, node, _ = graph
    stations = Inbox(node, GroundStationArray, common.TOPIC_GROUND_STATIONS, common.LATCHED)
    client = node.create_client(RegisterGroundStation, common.SERVICE_REGISTER)
    assert client.wait_for_service(timeout_sec=10.0)

    def call(action, token):
        req = RegisterGroundStation.Request(action=action, token=token, station=GroundStation(
            id="lagos", latitude_deg=6.52, longitude_deg=3.38, telescope_radius_m=0.5,
            detector_efficiency=0.5, background_rate_hz=1e3, dark_count_rate_hz=100.0,
            setting_angles_deg=[-22.5, 22.5]))
        future = client.call_async(req)
        assert spin_until(node, future.done, 10.0)
        return future.result()

    mine = "5" * 32
    first, again = (call(RegisterGroundStation.Request.JOIN, mine) for _ in range(2))
    assert first.accepted and again.accepted and first.token == again.token == mine, \
        (first.reason, again.reason)
    other = call(RegisterGroundStation.Request.JOIN, "6" * 32)
    assert not other.accepted and "already registered" in other.reason
    bad = call(RegisterGroundStation.Request.JOIN, "not hex")
    assert not bad.accepted and "hex digits" in bad.reason
    assert spin_until(node, lambda: stations.msgs and "lagos" in
                      [s.id for s in stations.msgs[-1].stations], 10.0)
    out = proc.output()
    assert out.count("station 'lagos' joined") == 1 and \
        "station 'lagos': its JOIN again, with its token: accepted, nothing changed" in out, \
        out[-2000:]
    assert call(RegisterGroundStation.Request.LEAVE, mine).accepted
    assert proc.alive()
