"""Shared set-up of the rerun_recorder tests (test_rerun_recorder.py, test_rerun_browser.py):
a known scene, published by a probe node to a recorder node, and the recorder's config."""

import math
import os

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from rosproc import spin_until

from bellshadow_msgs.msg import (
    BellShadow,
    BellTest,
    BellTestArray,
    CoincidenceCounts,
    Ephemeris,
    GroundStation,
    GroundStationArray,
    LinkGeometry,
    LinkGeometryArray,
    SatelliteState,
)
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import links_msg_of_rows, time_msg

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
    # the scene's tests come per link and on /bell_tests (the per-link contract): the batched
    # recorder takes them from batches/bell instead
    cfg = {"recorder": dict({"mode": "save", "rrd_path": str(tmp / "run.rrd")}, **recorder),
           "shadow": {"scenarios": ["single_downlink"]},
           "link_emulator": {"data_plane": "per_link"}}
    path = tmp / "config.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def recorder_values(diags):
    for m in diags[::-1]:
        for st in m.status:
            if st.name.endswith(": recorder"):
                return {kv.key: kv.value for kv in st.values}
    return {}


def proc_has_bag(proc) -> bool:
    """Whether the recorder process records a bag (its start-up line says so)."""
    return proc.wait_for_output("recording to Rerun", 30) and "rosbag2 bag" in proc.output()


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
        "clock": node.create_publisher(Clock, common.TOPIC_CLOCK, common.CLOCK),
    }
    diags = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    # with a bag the recorder reads each topic twice (the bag's raw reader, then the scene's
    # or the time source's): the topics are volatile, so publish once both are matched
    readers = 2 if proc_has_bag(proc) else 1
    assert spin_until(node, lambda: all(p.get_subscription_count() >= readers
                                        for p in pubs.values()), 30.0), proc.output()

    st = GroundStationArray(stations=[GroundStation(id=i, latitude_deg=la, longitude_deg=lo,
                                                    height_m=h) for i, la, lo, h in STATIONS])
    st.header.stamp = time_msg(T0_NS)
    pubs["stations"].publish(st)
    sent = {"eph": [], "bell": []}
    for step in range(N_STEPS):
        t = T0_NS + step * STEP_NS
        pubs["clock"].publish(Clock(clock=time_msg(t)))
        eph = Ephemeris(satellites=[SatelliteState(
            id=sid, position_ecef_m=sat_position(k, step), latitude_deg=10.0 * k + step,
            longitude_deg=-70.0 + k, altitude_m=500e3) for k, sid in enumerate(SATS)])
        eph.header.stamp = time_msg(t)
        pubs["eph"].publish(eph)
        sent["eph"].append(eph)
        pubs["links"].publish(links_msg_of_rows([LinkGeometry(
            link_id=lid, end_a=lid.split("__")[0], end_b=lid.split("__")[1], visible=True)
            for lid in LINKS], t))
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
                    shadow_area_m2=float(in_shadow.sum()) * 1e10, engine="tabulated",
                    pass_probability=np.linspace(0.0, 1.0, lat.size),
                    expected_shadow_area_m2=0.5 * lat.size * 1e10,
                    expected_shadow_area_sd_m2=1e10)
    sh.header.stamp = time_msg(T0_NS + 2 * STEP_NS)
    pubs["shadow"].publish(sh)
    sent["shadow"] = sh
    # A per-link topic, found by the recorder's topic scan (every 2 s), for a link that is not
    # in the geometry (so the verdict colours above stay as they are).
    # with bell_test's own QoS (its history: transient local), which the recorder asks for
    per_link = node.create_publisher(BellTest, f"/links/{PER_LINK}/bell", common.VERDICTS)
    assert spin_until(node, lambda: per_link.get_subscription_count() >= readers, 30.0), \
        proc.output()
    bt = BellTest(link_id=PER_LINK, scenario="single_downlink", n_runs=30, s_mean=2.61,
                  s_sigma=0.04, n_sigma=3.0, passed=True, qber=0.02, coincidence_rate_hz=321.0)
    bt.header.stamp = time_msg(T0_NS + STEP_NS)
    per_link.publish(bt)
    sent["per_link"] = bt
    # A per-link counts window: only a bag records it (recorder.bag_path).
    counts = node.create_publisher(CoincidenceCounts, f"/links/{PER_LINK}/counts",
                                   common.STREAM)
    if proc_has_bag(proc):
        assert spin_until(node, lambda: counts.get_subscription_count() >= 1, 30.0), \
            proc.output()
    cc = CoincidenceCounts(link_id=PER_LINK, window_index=7, sequence=0)
    cc.header.stamp = time_msg(T0_NS + 3 * STEP_NS)
    counts.publish(cc)
    sent["counts"] = cc
    pubs["per_link"] = per_link
    expected = 1 + 3 * N_STEPS + 1 + 1
    assert spin_until(node, lambda: int(recorder_values(diags).get("messages", -1)) >= expected,
                      30.0), (recorder_values(diags), proc.output())
    # Topics are not ordered among themselves: one more geometry, published after every
    # Bell test is known to be recorded, is drawn with the verdicts.
    pubs["links"].publish(links_msg_of_rows([LinkGeometry(
        link_id=lid, end_a=lid.split("__")[0], end_b=lid.split("__")[1], visible=True)
        for lid in LINKS], T0_NS + N_STEPS * STEP_NS))
    assert spin_until(node, lambda: int(recorder_values(diags).get("messages", -1))
                      >= expected + 1, 30.0), (recorder_values(diags), proc.output())
    assert recorder_values(diags)["errors"] == "0"
    for p in pubs.values():
        node.destroy_publisher(p)
    return sent


#: The default run, shortened to 120 sim s inside the pass (links are up from about 106 s to
#: 849 s after the default start; NYC is overhead at 450 s): the orbit is the default's (its
#: element-set epoch kept at the default start), the run starts 240 s later.
SHORT_RUN_START_UTC = "2026-06-21T00:04:00Z"
SHORT_RUN_DURATION_S = 120.0


def short_default_run_config(tmp, repo) -> str:
    """config/default.yaml as `make run` runs it, but for 120 sim s within the pass, saving
    its .rrd to ``tmp/bellshadow.rrd`` (mode save: no ports); the config's path."""
    with open(os.path.join(repo, "config", "default.yaml")) as f:
        cfg = yaml.safe_load(f)
    start = cfg["time"]["start_utc"]
    cfg["time"].update(start_utc=SHORT_RUN_START_UTC, duration_s=SHORT_RUN_DURATION_S)
    for ring in cfg["constellation"]["synthetic"]:
        ring["epoch_utc"] = start
    cfg["ground_stations_file"] = os.path.join(repo, "config", cfg["ground_stations_file"])
    cfg["recorder"].update(mode="save", rrd_path=str(tmp / "bellshadow.rrd"))
    path = tmp / "short_default.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def blueprint_rows(rrd_path: str, entity: str) -> dict:
    """The newest value of every component of a blueprint entity (e.g. ``/time_panel``) as the
    .rrd holds it (its blueprint store, read with Rerun's own reader): ``{component: value}``."""
    from rerun.chunk import RrdReader
    reader = RrdReader(rrd_path)
    stores = reader.blueprints()
    assert stores, f"{rrd_path}: no blueprint store"
    store = reader.store(store=stores[-1]).stream().collect()
    table = store.reader(index="blueprint", contents=entity).to_arrow_table()
    out = {}
    for name in table.column_names:
        if name.startswith(f"{entity}:"):
            values = [v for v in table.column(name).to_pylist() if v]
            if values:   # a batch of one
                out[name.split(":")[-1]] = values[-1][0] if len(values[-1]) == 1 else values[-1]
    return out


class ServedRrd:
    """`rerun --serve-web --bind 127.0.0.1 FILE.rrd` on free ports (the rerun binary itself,
    so that stopping it by pid stops the server); ``url`` opens its web viewer."""

    def __init__(self, rrd_path: str):
        import subprocess
        import urllib.parse

        from rosproc import free_port

        from bellshadow_ros.viz.sinks import rerun_cli
        self.grpc_port, self.web_port = free_port(), free_port()
        self.proc = subprocess.Popen(
            [rerun_cli(), "--serve-web", "--bind", "127.0.0.1", "--port", str(self.grpc_port),
             "--web-viewer-port", str(self.web_port), rrd_path],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            env=dict(os.environ, BROWSER="true"))
        self.pid = self.proc.pid
        grpc = f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"
        self.url = (f"http://127.0.0.1:{self.web_port}/?url="
                    + urllib.parse.quote(grpc, safe=""))

    def close(self) -> None:
        import subprocess
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


def blueprint_views(rrd_path: str) -> dict:
    """The views of the .rrd's blueprint by display name: ``{name: {"contents": [query
    lines], "class": view class}}``."""
    from rerun.chunk import RrdReader
    reader = RrdReader(rrd_path)
    store = reader.store(store=reader.blueprints()[-1]).stream().collect()
    table = store.reader(index="blueprint", contents="/view/**").to_arrow_table()

    def last(col):
        values = [v for v in table.column(col).to_pylist() if v]
        return values[-1] if values else None
    views = {}
    for col in table.column_names:
        if col.endswith(":ViewBlueprint:display_name"):
            entity = col.split(":")[0]
            contents = f"{entity}/ViewContents:ViewContents:query"
            views[last(col)[0]] = {
                "contents": last(contents) if contents in table.column_names else None,
                "class": last(f"{entity}:ViewBlueprint:class_identifier")}
    return views
