"""The rerun_recorder node in its own process, fed hand-made messages from this one; the saved
.rrd is read back with Rerun's own reader (rerun.chunk.RrdReader + the dataframe API)."""

import os
import socket

import numpy as np
import psutil
import pytest
from rerunscene import (
    LINKS,
    N_STEPS,
    PER_LINK,
    SATS,
    STATIONS,
    STEP_NS,
    T0_NS,
    make_config,
    publish_everything,
)
from rosproc import NodeProcess, free_port, spin_until

from bellshadow_ros.viz import style

# The probe node ``ros`` (module-scoped) is a fixture in conftest.py; the scene published to
# the recorder is in rerunscene.py.


@pytest.fixture(scope="module")
def saved(ros, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    path = make_config(tmp, bag_path=str(tmp / "run_bag"))
    proc = NodeProcess("rerun_recorder", path)
    try:
        sent = publish_everything(ros, proc)
    finally:
        code = proc.stop()
    assert code == 0, proc.output()
    from rerun.chunk import RrdReader
    store = RrdReader(str(tmp / "run.rrd")).store().stream().collect()
    return sent, store, proc.output(), str(tmp / "run_bag")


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


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_pass_probability_colour_map_and_expected_area(saved):
    """A shadow with pass probabilities (the tabulated engine): its cells again, coloured by
    probability (viridis, fainter where lower), and the expected area with its +-1 sd band."""
    sent, store, _, _ = saved
    sh = sent["shadow"]
    q = np.asarray(sh.pass_probability)
    for entity, comp in (
            ("/world/pass_probability/single_downlink/ring_00", "Points3D"),
            ("/map/pass_probability/single_downlink/ring_00", "GeoPoints")):
        t = table(store, entity)
        assert col(t, "sim_time") == [T0_NS + 2 * STEP_NS]
        colors = np.array(col(t, f"{entity}:{comp}:colors")[0], np.uint64)
        rgba = np.stack([(colors >> s) & 0xFF for s in (24, 16, 8, 0)], axis=1)
        np.testing.assert_array_equal(rgba, style.probability_colors(q))
        assert np.all(np.diff(rgba[:, 3].astype(int)) >= 0)       # more opaque as P rises
    base = "/plots/shadow_area/single_downlink/ring_00"
    mid = 0.5 * q.size * 1e4
    for name, km2 in (("expected", mid), ("expected_lower", mid - 1e4),
                      ("expected_upper", mid + 1e4)):
        got = col(table(store, f"{base}/{name}"), f"{base}/{name}:Scalars:scalars")[0]
        assert got[0] == pytest.approx(km2)


def test_stations_and_static_earth(saved):
    _, store, out, _ = saved
    t = table(store, "/world/stations")
    assert col(t, "/world/stations:Points3D:labels")[-1] == [s[0] for s in STATIONS]
    static = store.reader(index=None, contents="/world/earth/**").to_arrow_table()
    labels = static.column("/world/earth/cities:Points3D:labels").to_pylist()[0]
    assert "New York" in labels and "London" in labels
    from bellshadow_ros.viz.earth import outlines
    for name in ("coastlines", "borders"):
        strips = static.column(f"/world/earth/{name}:LineStrips3D:strips").to_pylist()[0]
        assert len(strips) == len(outlines()[name]) > 100
        geo = store.reader(index=None, contents=f"/map/earth/{name}").to_arrow_table()
        assert len(geo.column(f"/map/earth/{name}:GeoLineStrings:line_strings")
                   .to_pylist()[0]) == len(strips)
    legend = store.reader(index=None, contents="/legend").to_arrow_table()
    text = legend.column("/legend:TextDocument:text").to_pylist()[0][0]
    assert "Bell shadow" in text and "Pass probability" in text and "#" in text
    assert "recorder stopped" in out


def test_coastlines_are_drawn_without_a_network(tmp_path):
    """The outlines ship with the package: a recording made in a network namespace of its own
    (no interface but a down loopback) has them, and they trace known coasts."""
    import shutil
    import subprocess
    import sys
    if shutil.which("unshare") is None:
        pytest.fail("unshare (util-linux) is needed to cut the network off")
    rrd = tmp_path / "earth.rrd"
    code = ("import rerun as rr, sys\n"
            "from bellshadow_ros.viz.earth import log_earth\n"
            "rec = rr.RecordingStream('earth'); rec.save(sys.argv[1]); log_earth(rec)\n"
            "rec.flush(); rec.disconnect()\n")
    r = subprocess.run(["unshare", "--net", sys.executable, "-c", code, str(rrd)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    from rerun.chunk import RrdReader
    store = RrdReader(str(rrd)).store().stream().collect()
    t = store.reader(index=None, contents="/map/earth/coastlines").to_arrow_table()
    lines = t.column("/map/earth/coastlines:GeoLineStrings:line_strings").to_pylist()[0]
    pts = np.array([p for ln in lines for p in ln])
    # Cape of Good Hope, Cape Horn, the tip of Florida, Sri Lanka: each within 1 deg of a coast
    for lat, lon in ((-34.36, 18.47), (-55.98, -67.27), (25.12, -80.41), (5.92, 80.59)):
        assert np.min(np.hypot(pts[:, 0] - lat, pts[:, 1] - lon)) < 1.0, (lat, lon)
    assert not (np.hypot(pts[:, 0] - 0.0, pts[:, 1] + 140.0) < 10.0).any()  # mid-Pacific


def test_the_bag_reads_back_with_rosbags_in_sim_time(saved):
    """The rosbag2 bag (MCAP + metadata.yaml) reads back with `rosbags`, a reader this project
    did not write: every topic, the offered QoS, log times in sim time."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from bellshadow_ros.viz.bag import bag_typestore
    sent, _, _, bag = saved
    assert os.path.isfile(os.path.join(bag, "metadata.yaml"))
    store = bag_typestore()
    assert store.fielddefs.keys() >= get_typestore(Stores.ROS2_KILTED).fielddefs.keys()
    by_topic, times = {}, {}
    with Reader(bag) as reader:
        assert reader.connections and all(c.msgdef.data for c in reader.connections)
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        for conn, log_ns, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
            times.setdefault(conn.topic, []).append(log_ns)
    counts = {t: len(v) for t, v in by_topic.items()}
    assert {t: counts.get(t) for t in (
        "/constellation/ephemeris", "/links/geometry", "/ground_stations", "/bell_tests",
        "/shadows/single_downlink", f"/links/{PER_LINK}/bell", f"/links/{PER_LINK}/counts",
        "/clock")} == {
        "/constellation/ephemeris": N_STEPS, "/links/geometry": N_STEPS + 1,
        "/ground_stations": 1, "/bell_tests": N_STEPS, "/shadows/single_downlink": 1,
        f"/links/{PER_LINK}/bell": 1, f"/links/{PER_LINK}/counts": 1,
        "/clock": counts["/clock"]}
    # /clock's publishers keep a history of 1: a quick succession may reach a reader as less
    assert 1 <= counts["/clock"] <= N_STEPS
    assert counts.get("/diagnostics", 0) >= 1        # the recorder's own, at least
    assert str(qos["/ground_stations"].durability).endswith("TRANSIENT_LOCAL")
    assert str(qos[f"/links/{PER_LINK}/counts"].history).endswith("KEEP_ALL")
    # log times are sim time (the scene's /clock: T0 .. T0 + 3 steps), not wall time
    for topic, ts in times.items():
        assert all(T0_NS <= t <= T0_NS + N_STEPS * STEP_NS for t in ts), (topic, ts)
    eph = by_topic["/constellation/ephemeris"][-1]
    assert [list(s.position_ecef_m) for s in eph.satellites] == \
        [list(s.position_ecef_m) for s in sent["eph"][-1].satellites]
    assert eph.header.stamp.sec == sent["eph"][-1].header.stamp.sec
    assert list(by_topic["/shadows/single_downlink"][0].in_shadow) == \
        list(sent["shadow"].in_shadow)
    assert by_topic[f"/links/{PER_LINK}/counts"][0].window_index == 7


def test_the_bag_converts_with_reruns_mcap_importer(saved, tmp_path):
    """Rerun's own MCAP importer (`rerun mcap convert`, ROS 2 reflection) reads the bag's
    MCAP file: every topic becomes an entity."""
    import subprocess
    import warnings

    from rerun.chunk import RrdReader

    from bellshadow_ros.viz.sinks import rerun_cli
    _, _, _, bag = saved
    mcap = [f for f in os.listdir(bag) if f.endswith(".mcap")]
    assert len(mcap) == 1
    out = tmp_path / "bag.rrd"
    run = subprocess.run([rerun_cli(), "mcap", "convert", os.path.join(bag, mcap[0]),
                          "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        entities = set(RrdReader(str(out)).store().stream().collect().schema().entity_paths())
    for topic in ("/constellation/ephemeris", "/bell_tests", "/clock", f"/links/{PER_LINK}/counts"):
        assert any(e.startswith(topic) for e in entities), (topic, sorted(entities)[:40])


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


@pytest.mark.parametrize("mode", ["save", "auto"])
def test_a_recording_in_parts_closes_each_part_and_reads_back_as_one(tmp_path, monkeypatch,
                                                                   mode):
    """recorder.rrd_part_s: each part is a complete .rrd (footer written when the next one
    begins), opens on its own (the Earth and the stations are logged again into it), and the
    parts are one recording, each with the blueprint. In auto mode (save + serve) the file has
    a stream of its own, so the server goes on untouched."""
    from rerun.chunk import RrdReader

    from bellshadow_ros.viz import SceneRecorder
    from bellshadow_ros.viz.blueprint import default_blueprint
    from bellshadow_ros.viz.recordings import rrd_has_footer, rrd_parts
    from bellshadow_ros.viz.sinks import open_sinks
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = tmp_path / "rec.rrd"
    sinks = open_sinks(mode, rrd_path=str(path), connect_url="", grpc_port=free_port(),
                       web_port=free_port(), blueprint=default_blueprint())
    try:
        scene = SceneRecorder(sinks.rec)
        scene.start()
        scene.stations(T0_NS, ["nyc"], [40.7], [-74.0], [0.0])
        for part in (1, 2, 3):
            scene.bell_test(T0_NS + part * 10**9, "ring_00__nyc", 2.5, 0.1, 1.0, True, 0.02, 1.0)
            if part < 3:
                new = sinks.next_part()
                scene.restate(sinks.file_rec)
                assert new == str(tmp_path / f"rec.part{part + 1}.rrd")
        ids = {r.get_recording_id() for r in sinks.streams}
        assert len(ids) == 1 and len(sinks.streams) == (1 if mode == "save" else 2)
    finally:
        assert sinks.close() == []
    files = [p for p, _ in rrd_parts(str(path))]
    assert files == [str(path)] + [str(tmp_path / f"rec.part{k}.rrd") for k in (2, 3)]
    for f in files:
        assert rrd_has_footer(f), f
        assert len(RrdReader(f).blueprints()) == 1, f     # each part opens with the layout
        store = RrdReader(f).store().stream().collect()
        for entity in ("/world/stations", "/plots/s/ring_00__nyc/mean"):
            assert store.reader(index="sim_time", contents=entity).to_arrow_table().num_rows, \
                (f, entity)
