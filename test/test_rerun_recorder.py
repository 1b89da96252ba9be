"""The rerun_recorder node in its own process, fed hand-made messages from this one; the saved
.rrd is read back with Rerun's own reader (rerun.chunk.RrdReader + the dataframe API)."""

import math
import os
import socket

import numpy as np
import psutil
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from bellshadow_msgs.msg import (BellShadow, BellTest, BellTestArray, Ephemeris, GroundStation,
                                 GroundStationArray, LinkGeometry, LinkGeometryArray,
                                 SatelliteState)
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.convert import time_msg
from bellshadow_ros.viz import style

from rosproc import NodeProcess, spin_until

T0_NS = 1_782_000_000_000_000_000  # 2026-06-21T00:00:00Z (1782000000 s)
STEP_NS = 1_000_000_000
N_STEPS = 4
SATS = ("ring_00", "ring_01")
STATIONS = (("nyc", 40.7128, -74.006, 10.0), ("boston", 42.3601, -71.0589, 40.0))
LINKS = ("ring_00__nyc", "ring_00__boston", "ring_01__nyc")
PER_LINK = "ring_01__boston"


def sat_position(k: int, step: int) -> list[float]:
    """Known, distinct ECEF positions, metres (not an orbit; the recorder does not care)."""
    ang = 0.01 * step + 1.3 * k
    return [6.9e6 * math.cos(ang), 6.9e6 * math.sin(ang), 1.0e5 * step - 2.5e5 * k]


def s_value(j: int, step: int) -> float:
    return 2.1 + 0.1 * j + 0.05 * step


def shadow_grid():
    """A 1 deg grid patch over the US east coast: 25 x 21 cells, S rising to the east."""
    lat, lon = np.meshgrid(np.arange(30.0, 55.0, 1.0), np.arange(-85.0, -64.0, 1.0),
                           indexing="ij")
    lat, lon = lat.ravel(), lon.ravel()
    s = 1.8 + 0.05 * (lon + 85.0)            # 1.8 .. 2.8
    s[::17] = np.nan                          # some undefined cells
    in_shadow = np.nan_to_num(s, nan=0.0) - 0.3 >= 2.0
    return lat, lon, s, in_shadow


def make_config(tmp, **recorder):
    cfg = {"recorder": dict({"mode": "save", "rrd_path": str(tmp / "run.rrd")}, **recorder),
           "shadow": {"scenarios": ["single_downlink"]}}
    path = tmp / "config.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def recorder_values(diags):
    for m in diags[::-1]:
        for st in m.status:
            if st.name.endswith(": recorder"):
                return {kv.key: kv.value for kv in st.values}
    return {}


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    node = Node("rerun_recorder_probe")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def publish_everything(node, proc):
    """Publish a known scene; return what was published. Waits for the recorder to log it."""
    pubs = {
        "eph": node.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE),
        "links": node.create_publisher(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY,
                                       common.RELIABLE),
        "stations": node.create_publisher(GroundStationArray, common.TOPIC_GROUND_STATIONS,
                                          common.LATCHED),
        "bell": node.create_publisher(BellTestArray, "/bell_tests", common.RELIABLE),
        "shadow": node.create_publisher(BellShadow, "/shadows/single_downlink",
                                        common.RELIABLE),
    }
    diags = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    assert spin_until(node, lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()),
                      30.0), proc.output()

    st = GroundStationArray(stations=[GroundStation(id=i, latitude_deg=la, longitude_deg=lo,
                                                    height_m=h) for i, la, lo, h in STATIONS])
    st.header.stamp = time_msg(T0_NS)
    pubs["stations"].publish(st)
    sent = {"eph": [], "bell": []}
    for step in range(N_STEPS):
        t = T0_NS + step * STEP_NS
        eph = Ephemeris(satellites=[SatelliteState(
            id=sid, position_ecef_m=sat_position(k, step), latitude_deg=10.0 * k + step,
            longitude_deg=-70.0 + k, altitude_m=500e3) for k, sid in enumerate(SATS)])
        eph.header.stamp = time_msg(t)
        pubs["eph"].publish(eph)
        sent["eph"].append(eph)
        la = LinkGeometryArray(links=[LinkGeometry(link_id=lid, end_a=lid.split("__")[0],
                                                   end_b=lid.split("__")[1], visible=True)
                                      for lid in LINKS])
        la.header.stamp = time_msg(t)
        pubs["links"].publish(la)
        # Link 0 passes, link 1 fails, link 2 has no test.
        tests = []
        for j, lid in enumerate(LINKS[:2]):
            bt = BellTest(link_id=lid, scenario="single_downlink", n_runs=30,
                          s_mean=s_value(j, step), s_sigma=0.02 + 0.01 * j, n_sigma=3.0,
                          passed=(j == 0), qber=0.03 + 0.01 * j + 0.001 * step,
                          coincidence_rate_hz=1000.0 * (j + 1) + step)
            bt.header.stamp = time_msg(t)
            tests.append(bt)
        ba = BellTestArray(tests=tests)
        ba.header.stamp = time_msg(t)
        pubs["bell"].publish(ba)
        sent["bell"].append(ba)
        rclpy.spin_once(node, timeout_sec=0.02)
    lat, lon, s, in_shadow = shadow_grid()
    sh = BellShadow(scenario="single_downlink", satellite_ids=["ring_00"], grid_kind="latlon",
                    grid_step_deg=1.0, latitude_deg=lat.tolist(), longitude_deg=lon.tolist(),
                    cell_area_m2=[1e10] * lat.size, s_mean=s.tolist(),
                    s_sigma=[0.05] * lat.size, visible=[True] * lat.size,
                    in_shadow=in_shadow.tolist(), n_sigma=3.0, n_runs=30, t_acq_s=1e-3,
                    visibility_area_m2=lat.size * 1e10,
                    shadow_area_m2=float(in_shadow.sum()) * 1e10)
    sh.header.stamp = time_msg(T0_NS + 2 * STEP_NS)
    pubs["shadow"].publish(sh)
    sent["shadow"] = sh
    # A per-link topic, found by the recorder's topic scan (every 2 s), for a link that is not
    # in the geometry (so the verdict colours above stay as they are).
    per_link = node.create_publisher(BellTest, f"/links/{PER_LINK}/bell", common.RELIABLE)
    assert spin_until(node, lambda: per_link.get_subscription_count() >= 1, 30.0), proc.output()
    bt = BellTest(link_id=PER_LINK, scenario="single_downlink", n_runs=30, s_mean=2.61,
                  s_sigma=0.04, n_sigma=3.0, passed=True, qber=0.02, coincidence_rate_hz=321.0)
    bt.header.stamp = time_msg(T0_NS + STEP_NS)
    per_link.publish(bt)
    sent["per_link"] = bt
    pubs["per_link"] = per_link
    expected = 1 + 3 * N_STEPS + 1 + 1
    assert spin_until(node, lambda: int(recorder_values(diags).get("messages", -1)) >= expected,
                      30.0), (recorder_values(diags), proc.output())
    # Topics are not ordered among themselves: one more geometry, published after every
    # Bell test is known to be recorded, is drawn with the verdicts.
    la = LinkGeometryArray(links=[LinkGeometry(link_id=lid, end_a=lid.split("__")[0],
                                               end_b=lid.split("__")[1], visible=True)
                                  for lid in LINKS])
    la.header.stamp = time_msg(T0_NS + N_STEPS * STEP_NS)
    pubs["links"].publish(la)
    assert spin_until(node, lambda: int(recorder_values(diags).get("messages", -1))
                      >= expected + 1, 30.0), (recorder_values(diags), proc.output())
    assert recorder_values(diags)["errors"] == "0"
    for p in pubs.values():
        node.destroy_publisher(p)
    return sent


@pytest.fixture(scope="module")
def saved(ros, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    path = make_config(tmp, mcap_path=str(tmp / "run.mcap"))
    proc = NodeProcess("rerun_recorder", path)
    try:
        sent = publish_everything(ros, proc)
    finally:
        code = proc.stop()
    assert code == 0, proc.output()
    from rerun.chunk import RrdReader
    store = RrdReader(str(tmp / "run.rrd")).store().stream().collect()
    return sent, store, proc.output(), str(tmp / "run.mcap")


def table(store, entity):
    """Rows of one entity on the sim_time timeline, as a pyarrow table sorted by time."""
    t = store.reader(index="sim_time", contents=entity).to_arrow_table()
    t = t.sort_by("sim_time")
    return t


def col(t, name):
    """A column as Python values, timestamps as integer nanoseconds."""
    c = t.column(name)
    if str(c.type).startswith("timestamp"):
        return c.cast("int64").to_pylist()
    return c.to_pylist()


def test_satellite_positions_equal_the_ephemeris_messages(saved):
    sent, store, _, _ = saved
    t = table(store, "/world/satellites")
    assert col(t, "sim_time") == [T0_NS + k * STEP_NS for k in range(N_STEPS)]
    positions = col(t, "/world/satellites:Points3D:positions")
    labels = col(t, "/world/satellites:Points3D:labels")
    for row, msg, lab in zip(positions, sent["eph"], labels):
        want = np.array([s.position_ecef_m for s in msg.satellites]) * style.SCENE_PER_M
        # Rerun stores positions as float32: equal to the message at that precision.
        np.testing.assert_array_equal(np.array(row, np.float32), want.astype(np.float32))
        assert lab == list(SATS)
    m = table(store, "/map/satellites")
    for row, msg in zip(col(m, "/map/satellites:GeoPoints:positions"), sent["eph"]):
        np.testing.assert_allclose(row, [[s.latitude_deg, s.longitude_deg]
                                         for s in msg.satellites])


def test_link_s_series_equals_its_bell_tests(saved):
    sent, store, _, _ = saved
    for j, lid in enumerate(LINKS[:2]):
        t = table(store, f"/plots/s/{lid}/mean")
        assert col(t, "sim_time") == [T0_NS + k * STEP_NS for k in range(N_STEPS)]
        got = [v[0] for v in col(t, f"/plots/s/{lid}/mean:Scalars:scalars")]
        want = [[x for x in m.tests if x.link_id == lid][0].s_mean for m in sent["bell"]]
        assert got == want  # Scalars are float64: exact
        lo = [v[0] for v in col(table(store, f"/plots/s/{lid}/lower"),
                                f"/plots/s/{lid}/lower:Scalars:scalars")]
        sig = [[x for x in m.tests if x.link_id == lid][0].s_sigma for m in sent["bell"]]
        np.testing.assert_allclose(lo, np.array(want) - 3.0 * np.array(sig), rtol=1e-12)
        q = [v[0] for v in col(table(store, f"/plots/qber/{lid}"),
                               f"/plots/qber/{lid}:Scalars:scalars")]
        assert q == [[x for x in m.tests if x.link_id == lid][0].qber for m in sent["bell"]]
    t = table(store, f"/plots/s/{PER_LINK}/mean")  # from its own /links/<id>/bell topic
    assert col(t, "sim_time") == [T0_NS + STEP_NS]
    assert col(t, f"/plots/s/{PER_LINK}/mean:Scalars:scalars") == [[sent["per_link"].s_mean]]
    bound = col(table(store, "/plots/s/local_bound"), "/plots/s/local_bound:Scalars:scalars")
    assert {v[0] for v in bound} == {2.0}
    limit = col(table(store, "/plots/qber/security_limit"),
                "/plots/qber/security_limit:Scalars:scalars")
    assert {v[0] for v in limit} == {0.11}


def test_links_are_coloured_by_their_verdict(saved):
    _, store, _, _ = saved
    t = table(store, "/world/links")
    colors = col(t, "/world/links:LineStrips3D:colors")
    labels = col(t, "/world/links:LineStrips3D:labels")
    assert labels[-1] == list(LINKS)

    def rgba(u32):
        return tuple((u32 >> s) & 0xFF for s in (24, 16, 8, 0))
    # The last geometry was logged after the tests had been recorded: pass, fail, no test.
    assert [rgba(c) for c in colors[-1]] == [style.PASS, style.FAIL, style.NO_TEST]


def test_shadow_cells_count_and_colours(saved):
    sent, store, _, _ = saved
    sh = sent["shadow"]
    n = len(sh.latitude_deg)
    for entity, comp in (("/world/shadows/single_downlink/ring_00/cells", "Points3D:positions"),
                         ("/map/shadows/single_downlink/ring_00/cells", "GeoPoints:positions")):
        t = table(store, entity)
        assert col(t, "sim_time") == [T0_NS + 2 * STEP_NS]
        assert len(col(t, f"{entity}:{comp}")[0]) == n
        colors = np.array(col(t, f"{entity}:{comp.split(':')[0]}:colors")[0], np.uint64)
        rgba = np.stack([(colors >> s) & 0xFF for s in (24, 16, 8, 0)], axis=1)
        inside = np.array(sh.in_shadow)
        np.testing.assert_array_equal(rgba, style.shadow_cell_colors(sh.s_mean, sh.in_shadow))
        # In the shadow: the ramp between amber (S = 2) and green (2 sqrt 2), greener with S;
        # outside: the two slate greys (undefined where S is NaN).
        lo = np.minimum(style.CELL_RAMP_LO, style.CELL_RAMP_HI)
        hi = np.maximum(style.CELL_RAMP_LO, style.CELL_RAMP_HI)
        assert ((rgba[inside, :3] >= lo - 0.5) & (rgba[inside, :3] <= hi + 0.5)).all()
        s_in = np.array(sh.s_mean)[inside]
        assert np.corrcoef(s_in, rgba[inside, 1])[0, 1] > 0.9  # green channel rises with S
        nan = ~np.isfinite(np.array(sh.s_mean))
        assert (rgba[~inside & nan] == style.CELL_UNDEFINED).all()
        assert (rgba[~inside & ~nan] == style.CELL_OUTSIDE).all()
        assert inside.sum() > 0 and (~inside).sum() > 0
    geo = col(table(store, "/map/shadows/single_downlink/ring_00/cells"),
              "/map/shadows/single_downlink/ring_00/cells:GeoPoints:positions")[0]
    np.testing.assert_allclose(geo, np.column_stack([sh.latitude_deg, sh.longitude_deg]))
    entity = "/map/shadows/single_downlink/ring_00/visibility_outline"
    outline = col(table(store, entity), f"{entity}:GeoLineStrings:line_strings")
    ring = np.array(outline[0][0])
    # The patch spans 30..54 N, 85..65 W: the outline is its boundary, half a cell outside.
    assert ring[:, 0].min() == pytest.approx(29.5) and ring[:, 0].max() == pytest.approx(54.5)
    assert ring[:, 1].min() == pytest.approx(-85.5) and ring[:, 1].max() == pytest.approx(-64.5)


def test_stations_and_static_earth(saved):
    _, store, out, _ = saved
    t = table(store, "/world/stations")
    assert col(t, "/world/stations:Points3D:labels")[-1] == [s[0] for s in STATIONS]
    static = store.reader(index=None, contents="/world/earth/**").to_arrow_table()
    labels = static.column("/world/earth/cities:Points3D:labels").to_pylist()[0]
    assert "New York" in labels and "London" in labels
    assert "recorder stopped" in out


def test_mcap_holds_the_topics_with_their_definitions(saved):
    """The MCAP file decodes with its own embedded ros2msg schemas (as ros2 bag / Foxglove
    would) and holds every message the recorder received."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    sent, _, _, mcap_path = saved
    by_topic = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            by_topic.setdefault(channel.topic, []).append((schema.name, decoded))
    assert {t: len(v) for t, v in by_topic.items()} == {
        common.TOPIC_EPHEMERIS: N_STEPS, common.TOPIC_LINK_GEOMETRY: N_STEPS + 1,
        common.TOPIC_GROUND_STATIONS: 1, "/bell_tests": N_STEPS, "/shadows/single_downlink": 1,
        f"/links/{PER_LINK}/bell": 1}
    name, eph = by_topic[common.TOPIC_EPHEMERIS][-1]
    assert name == "bellshadow_msgs/msg/Ephemeris"
    assert [list(s.position_ecef_m) for s in eph.satellites] == \
        [list(s.position_ecef_m) for s in sent["eph"][-1].satellites]
    assert eph.header.stamp.sec == sent["eph"][-1].header.stamp.sec
    _, shadow = by_topic["/shadows/single_downlink"][0]
    assert list(shadow.in_shadow) == list(sent["shadow"].in_shadow)


def test_serve_mode_listens_on_loopback_only(ros, tmp_path):
    grpc_port, web_port = free_port(), free_port()
    path = make_config(tmp_path, mode="serve", grpc_port=grpc_port, web_port=web_port)
    proc = NodeProcess("rerun_recorder", path)
    try:
        assert proc.wait_for_output("recording to Rerun", 30.0), proc.output()
        parent = psutil.Process(proc.pid)

        def listening():
            out = []
            for p in [parent] + parent.children(recursive=True):
                try:
                    out += [c for c in p.net_connections(kind="inet")
                            if c.status == psutil.CONN_LISTEN]
                except psutil.NoSuchProcess:
                    pass
            return out
        ports = {grpc_port, web_port}
        assert spin_until(ros, lambda: ports <= {c.laddr.port for c in listening()}, 20.0), \
            (listening(), proc.output())
        socks = listening()
        assert socks and all(c.laddr.ip == "127.0.0.1" for c in socks), socks
    finally:
        code = proc.stop()
    assert code == 0, proc.output()


def test_serve_mode_refuses_a_busy_port(tmp_path):
    """Rerun only logs a failed bind and carries on; the node refuses to start instead."""
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        path = make_config(tmp_path, mode="serve", grpc_port=port, web_port=free_port())
        proc = NodeProcess("rerun_recorder", path)
        try:
            proc.proc.wait(timeout=30)
        finally:
            code = proc.stop()
    assert code == 2, proc.output()
    assert f"recorder.grpc_port: cannot listen on 127.0.0.1:{port}" in proc.output()
    assert "config.yaml" in proc.output()


def test_auto_mode_takes_a_free_port_when_the_configured_one_is_busy(tmp_path, monkeypatch):
    from bellshadow_ros.viz.sinks import open_sinks
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        sinks = open_sinks("auto", rrd_path=str(tmp_path / "a.rrd"), connect_url="",
                           grpc_port=port, web_port=free_port())
        try:
            assert sinks.rrd_path and sinks.web_url
            assert f":{port}/" not in sinks.grpc_url
            assert any(f"cannot listen on 127.0.0.1:{port}" in n for n in sinks.notes)
        finally:
            sinks.close()
    assert (tmp_path / "a.rrd").exists()


def test_scene_refuses_mismatched_shadow_arrays():
    """Bad input is refused naming the field (the node counts it and reports it in
    /diagnostics last_error), never drawn half-right."""
    import rerun as rr
    from bellshadow_ros.viz import SceneRecorder
    rec = rr.RecordingStream("bellshadow_test")
    rec.memory_recording()
    scene = SceneRecorder(rec)
    with pytest.raises(ValueError, match="BellShadow.s_mean: 2 values for 3 cells"):
        scene.shadow(T0_NS, "single_downlink", ["ring_00"], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0],
                     [2.5, 2.5], [True] * 3, [True] * 3, 1.0, 0.0, 0.0)


def test_repeated_and_late_bell_tests():
    """/bell_tests repeats each link's latest test: logged once; a late older test is logged
    at its own time but does not change the link's verdict."""
    import rerun as rr
    from bellshadow_ros.viz import SceneRecorder
    rec = rr.RecordingStream("bellshadow_test")
    rec.memory_recording()
    scene = SceneRecorder(rec)
    args = (2.5, 0.05, 3.0)
    assert scene.bell_test(T0_NS + 2, "a__b", *args, True, 0.03, 1e3)
    assert not scene.bell_test(T0_NS + 2, "a__b", *args, True, 0.03, 1e3)
    assert scene.bell_test(T0_NS + 1, "a__b", *args, False, 0.03, 1e3)
    assert scene.verdict("a__b") is True and scene.counts["bell_tests"] == 2
    assert scene.verdict("c__d") is None


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the CLI is killed mid-stream
def test_connect_mode_streams_to_a_running_viewer(ros, tmp_path):
    """connect: the node streams to a Rerun gRPC server given by URL (here the rerun CLI
    saving what it receives, in its own process), and the data arrives."""
    import signal
    import subprocess
    from rerun.chunk import RrdReader
    from bellshadow_ros.viz.sinks import rerun_cli
    port = free_port()
    received = tmp_path / "received.rrd"
    viewer = subprocess.Popen([rerun_cli(), "--bind", "127.0.0.1", "--port", str(port),
                               "--save", str(received)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        path = make_config(tmp_path, mode="connect",
                           connect_url=f"rerun+http://127.0.0.1:{port}/proxy")
        proc = NodeProcess("rerun_recorder", path)
        try:
            sent = publish_everything(ros, proc)
        finally:
            code = proc.stop()
        assert code == 0, proc.output()

        def satellites_rows():
            if not received.exists():
                return 0
            try:
                store = RrdReader(str(received)).stream().collect()
                t = store.reader(index="sim_time", contents="/world/satellites").to_arrow_table()
                return t.num_rows
            except Exception:  # noqa: BLE001 - partially written file: try again
                return 0
        assert spin_until(ros, lambda: satellites_rows() == N_STEPS, 20.0)
    finally:
        os.kill(viewer.pid, signal.SIGKILL)  # the CLI ignores SIGINT/SIGTERM while saving
        viewer.wait(timeout=5)
    store = RrdReader(str(received)).stream().collect()
    t = table(store, "/world/satellites")
    want = np.array([s.position_ecef_m for s in sent["eph"][-1].satellites]) * style.SCENE_PER_M
    np.testing.assert_array_equal(np.array(col(t, "/world/satellites:Points3D:positions")[-1],
                                           np.float32), want.astype(np.float32))


def test_auto_mode_is_spawn_with_a_display_else_save_and_serve():
    from bellshadow_ros.viz.sinks import resolve_mode
    assert resolve_mode("auto", {}) == ["save", "serve"]
    assert resolve_mode("auto", {"DISPLAY": ":0"}) == ["spawn"]
    assert resolve_mode("auto", {"WAYLAND_DISPLAY": "wayland-0"}) == ["spawn"]
    assert resolve_mode("save", {"DISPLAY": ":0"}) == ["save"]
    with pytest.raises(ValueError, match="recorder.mode: 'web' is not one of"):
        resolve_mode("web", {})
