"""The shadow node in its own process, fed hand-made Ephemeris messages from this one."""

import numpy as np
import psutil
import pytest
import yaml
from rosproc import NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_msgs.msg import BellShadow, Ephemeris
from bellshadow_msgs.srv import ComputeShadow
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import ephemeris_msg, time_msg, time_ns

START = "2026-06-21T00:00:00Z"
START_NS = 1782000000 * 1_000_000_000  # 2026-06-21T00:00:00Z
CONFIG = {
    "seed": 7,
    "time": {"start_utc": START},
    "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1}]},
    "hardware": {"sat_dark_count_rate_hz": 0.0},
    "station_defaults": {"background_rate_hz": 0.0, "dark_count_rate_hz": 0.0},
    "ground_stations": [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006}],
    "bell": {"t_acq_s": 1e-3, "key_settings": False},
    "shadow": {"grid_step_deg": 1.0, "period_s": 1.0,
               "scenarios": ["single_downlink", "double_downlink"],
               "reference_station": "subsatellite",
               # the Monte Carlo in two worker processes (tasks of 500 pairs): the same shadows
               "workers": 2, "pairs_per_task": 500},
}
INSTANTS_S = [0.0, 600.0, 1200.0, 2400.0]


@pytest.fixture
def graph(tmp_path_factory):
    path = tmp_path_factory.mktemp("shadow") / "config.yaml"
    path.write_text(yaml.safe_dump(CONFIG))
    proc = NodeProcess("shadow", str(path))
    node = start_probe("ephemeris")    # plays the ephemeris: the only source the node trusts
    yield proc, node
    stop_probe(node)
    workers = psutil.Process(proc.pid).children(recursive=True)
    assert any("multiprocessing" in " ".join(w.cmdline()) for w in workers), workers
    code = proc.stop()
    assert code == 0, proc.output()
    _, alive = psutil.wait_procs(workers, timeout=10.0)  # the pool ends with its node
    assert not alive, alive


def centroid(msg):
    lat = np.radians(np.asarray(msg.latitude_deg))
    lon = np.radians(np.asarray(msg.longitude_deg))
    w = np.asarray(msg.cell_area_m2) * np.asarray(msg.in_shadow)
    v = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)
    m = (v * w[:, None]).sum(axis=0)
    m /= np.linalg.norm(m)
    return m


def unit(lat_deg, lon_deg):
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    return np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])


def test_shadows_follow_the_satellite_and_service_computes_on_demand(graph):
    proc, node = graph
    assert proc.wait_for_output("shadows", 30.0), proc.output()
    got = {"single_downlink": [], "double_downlink": []}
    for sc in got:
        node.create_subscription(BellShadow, f"/shadows/{sc}", got[sc].append, common.RELIABLE)
    pub = node.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)
    assert spin_until(node, lambda: pub.get_subscription_count() > 0, 20.0), proc.output()
    sats = polar_ring(1, 500e3, START)
    c = Constellation(sats)
    ts = timescale()
    # a broken state first: left out with a warning, the node keeps going
    broken = ephemeris_msg(c.at(ts.utc(2026, 6, 21, 0, 0, 0.0)), sats, START_NS - 10**12)
    broken.satellites[0].position_ecef_m[0] = float("nan")
    pub.publish(broken)
    assert proc.wait_for_output("non-finite state", 20.0), proc.output()
    sent = {}
    for t_s in INSTANTS_S:
        st = c.at(ts.utc(2026, 6, 21, 0, 0, t_s))
        ns = START_NS + int(t_s * 1e9)
        sent[ns] = (float(np.degrees(st.latitude_rad[0])), float(np.degrees(st.longitude_rad[0])))
        pub.publish(ephemeris_msg(st, sats, ns))
        spin_until(node, lambda: False, 0.2)
    assert spin_until(node, lambda: len(got["single_downlink"]) >= len(INSTANTS_S)
                      and len(got["double_downlink"]) >= len(INSTANTS_S), 60.0), proc.output()

    step_rad = np.radians(CONFIG["shadow"]["grid_step_deg"])
    for msg in got["single_downlink"]:
        ns = time_ns(msg.header.stamp)
        assert ns in sent and msg.satellite_ids == ["ring_00"] and msg.header.frame_id == "earth"
        n = len(msg.latitude_deg)
        assert n > 1000 and len(msg.in_shadow) == len(msg.s_mean) == len(msg.qber) == n
        assert all(msg.visible) and 0 < msg.shadow_area_m2 < msg.visibility_area_m2
        assert 0 < msg.shadow_fraction < 1
        sub = sent[ns]
        assert msg.subsatellite_latitude_deg == pytest.approx(sub[0], abs=1e-6)
        # at zero noise the shadow is centred under the satellite, within one grid step
        ang = np.arccos(np.clip(centroid(msg) @ unit(*sub), -1, 1))
        assert ang < step_rad, (ns, np.degrees(ang))
    # and it moves with the satellite: the four centroids are far apart
    cs = [centroid(m) for m in got["single_downlink"]]
    assert min(np.arccos(np.clip(a @ b, -1, 1)) for i, a in enumerate(cs) for b in cs[i + 1:]) \
        > np.radians(10)
    for msg in got["double_downlink"]:
        assert msg.reference_id == "subsatellite"
        assert msg.shadow_area_m2 <= msg.visibility_area_m2

    client = node.create_client(ComputeShadow, common.SERVICE_COMPUTE)
    assert client.wait_for_service(timeout_sec=10.0)

    def call(**kw):
        fut = client.call_async(ComputeShadow.Request(**kw))
        assert spin_until(node, fut.done, 60.0), proc.output()
        return fut.result()

    # the latest ephemeris, the same parameters: the same shadow as published
    r = call(scenario="single_downlink")
    assert r.success, r.reason
    last = [m for m in got["single_downlink"] if time_ns(m.header.stamp) == max(sent)][0]
    assert list(r.shadows[0].in_shadow) == list(last.in_shadow)
    # an instant propagated by the node, longer runs: a larger shadow
    t_ns = START_NS + 3000 * 10**9
    r1 = call(scenario="single_downlink", stamp=time_msg(t_ns))
    r10 = call(scenario="single_downlink", stamp=time_msg(t_ns), t_acq_s=1e-2, grid_step_deg=2.0)
    assert r1.success and r10.success, (r1.reason, r10.reason)
    assert time_ns(r10.shadows[0].header.stamp) == t_ns and r10.shadows[0].grid_step_deg == 2.0
    assert r10.shadows[0].shadow_fraction > r1.shadows[0].shadow_fraction
    r = call(scenario="double_downlink", reference_id="nyc", stamp=time_msg(t_ns))
    assert r.success and r.shadows[0].reference_id == "nyc"
    # refusals name the field
    for kw, field in ((dict(scenario="triple"), "scenario"),
                      (dict(scenario="swap", reference_id="atlantis"), "reference_id"),
                      (dict(scenario="swap", swap_probability=1.5), "swap_probability"),
                      (dict(scenario="single_downlink", satellite_ids=["nope"]), "satellite_ids"),
                      (dict(scenario="single_downlink", grid_step_deg=0.7), "grid_step_deg")):
        r = call(**kw)
        assert not r.success and r.reason.startswith(field), (kw, r.reason)
    # a request past the cost cap is refused at once, naming the cells it would take
    r = call(scenario="single_downlink", grid_step_deg=0.1)
    assert not r.success and r.reason.startswith("grid_step_deg") and "cells" in r.reason
    assert proc.alive()


def test_with_the_ephemeris_node_in_another_process(tmp_path):
    """ephemeris (sim time 20x) and shadow in their own processes: shadows every 10 sim s,
    each centred within one grid step of that instant's sub-satellite point."""
    cfg = dict(CONFIG, time={"start_utc": START, "time_scale": 20.0},
               shadow=dict(CONFIG["shadow"], period_s=10.0, scenarios=["single_downlink"]),
               launch={"nodes": ["ephemeris", "shadow"]})
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(cfg))
    node = start_probe("shadow_probe2")
    got, eph = [], {}
    node.create_subscription(BellShadow, "/shadows/single_downlink", got.append, common.RELIABLE)
    node.create_subscription(Ephemeris, common.TOPIC_EPHEMERIS,
                             lambda m: eph.__setitem__(time_ns(m.header.stamp), m),
                             common.RELIABLE)
    shadow = NodeProcess("shadow", str(path))
    ephem = NodeProcess("ephemeris", str(path))
    try:
        assert spin_until(node, lambda: len(got) >= 3, 60.0), shadow.output() + ephem.output()
        stamps = [time_ns(m.header.stamp) for m in got]
        assert all(b - a >= 10 * 10**9 for a, b in zip(stamps, stamps[1:]))
        for msg in got:
            e = eph.get(time_ns(msg.header.stamp))
            if e is None:  # published before this probe heard it: use the shadow's own field
                sub = (msg.subsatellite_latitude_deg, msg.subsatellite_longitude_deg)
            else:
                sub = (e.satellites[0].latitude_deg, e.satellites[0].longitude_deg)
                assert msg.subsatellite_latitude_deg == pytest.approx(sub[0], abs=1e-6)
            ang = np.arccos(np.clip(centroid(msg) @ unit(*sub), -1, 1))
            assert ang < np.radians(CONFIG["shadow"]["grid_step_deg"])
    finally:
        stop_probe(node)
        assert ephem.stop() == 0, ephem.output()
        assert shadow.stop() == 0, shadow.output()


def test_the_tabulated_engine_publishes_each_cells_pass_probability(tmp_path):
    """``shadow.engine: tabulated``: each message carries its cells' pass probabilities and the
    expected shadow area, and equals the library's shadows of that state (same seeds)."""
    from bellshadow_ros.core.config import load_config
    from bellshadow_ros.core.earth.grid import make_grid
    from bellshadow_ros.core.shadow import ShadowParams
    from bellshadow_ros.core.shadow.engine import graph_shadows
    cfg = dict(CONFIG, station_defaults={"background_rate_hz": 1e3, "dark_count_rate_hz": 100.0},
               shadow=dict(CONFIG["shadow"], scenarios=["single_downlink", "qber"],
                           engine="tabulated", workers=1))
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(cfg))
    proc = NodeProcess("shadow", str(path))
    node = start_probe("ephemeris")
    got = {"single_downlink": [], "qber": []}
    try:
        for sc in got:
            node.create_subscription(BellShadow, f"/shadows/{sc}", got[sc].append,
                                     common.RELIABLE)
        pub = node.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)
        assert spin_until(node, lambda: pub.get_subscription_count() > 0, 20.0), proc.output()
        sats = polar_ring(1, 500e3, START)
        st = Constellation(sats).at(timescale().utc(2026, 6, 21, 0, 0, 600.0))
        ns = START_NS + 600 * 10**9
        pub.publish(ephemeris_msg(st, sats, ns))
        assert spin_until(node, lambda: all(got.values()), 60.0), proc.output()
        loaded = load_config(str(path))
        for sc, msgs in got.items():
            msg = msgs[0]
            q = np.asarray(msg.pass_probability)
            n = len(msg.latitude_deg)
            assert msg.engine == "tabulated" and q.size == n > 1000
            assert np.all((q >= 0) & (q <= 1)) and 0 < q.mean() < 1
            a = np.asarray(msg.cell_area_m2)
            assert msg.expected_shadow_area_m2 == pytest.approx(a @ q, rel=1e-9)
            assert msg.expected_shadow_area_sd_m2 == pytest.approx(
                np.sqrt((a * a) @ (q * (1 - q))), rel=1e-9)
            assert np.isnan(msg.s_mean).all() and all(v == -1 for v in msg.n_undefined_runs)
            lib = graph_shadows(loaded["seed"], sc, ["ring_00"], st.position_ecef_m,
                                st.velocity_ecef_mps, ns, make_grid(1.0),
                                ShadowParams.from_config(loaded))[0]
            np.testing.assert_allclose(q, lib.pass_probability, rtol=0, atol=1e-12)
            assert list(msg.in_shadow) == lib.passed.tolist()
    finally:
        stop_probe(node)
        assert proc.stop() == 0, proc.output()
