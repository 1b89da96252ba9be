"""The markers node: the graph in standard types (visualization_msgs/MarkerArray in frame
`earth`, sensor_msgs/NavSatFix per station) that RViz and Foxglove display, and the Foxglove
layout that shows them."""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np
from conftest import REPO
from rosproc import Inbox, NodeProcess, spin_until, write_graph_config
from sensor_msgs.msg import NavSatFix
from visualization_msgs.msg import Marker, MarkerArray

from bellshadow_msgs.msg import Ephemeris
from bellshadow_ros.core.earth.geometry import geodetic_to_ecef
from bellshadow_ros.nodes import common

STATIONS = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006, "height_m": 10.0},
            {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}]
CONFIG = {"time": {"start_utc": "2026-06-21T00:07:30Z", "time_scale": 10.0},
          "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1,
                                           "raan_deg": 197.0, "phase_deg": 12.2,
                                           "epoch_utc": "2026-06-21T00:00:00Z"}]},
          "ground_stations": STATIONS}


def test_markers_and_fixes_show_satellites_stations_and_visible_links(tmp_path, probe):
    path = write_graph_config(tmp_path, CONFIG)
    markers = Inbox(probe, MarkerArray, "/markers", common.RELIABLE)
    eph = Inbox(probe, Ephemeris, "/" + common.TOPIC_EPHEMERIS, common.RELIABLE)
    fixes = {s["id"]: Inbox(probe, NavSatFix, f"/ground_stations/{s['id']}/fix", common.LATCHED)
             for s in STATIONS}
    procs = [NodeProcess("markers", path), NodeProcess("ephemeris", path)]
    try:
        assert procs[0].wait_for_output("markers in frame earth on /markers", 30), \
            procs[0].output()

        def stamp_of(a):
            return (a.markers[0].header.stamp.sec, a.markers[0].header.stamp.nanosec)

        def drawn():
            """The latest marker array with both links whose ephemeris the probe heard."""
            stamps = {(e.header.stamp.sec, e.header.stamp.nanosec): e for e in eph.msgs}
            for a in reversed(markers.msgs):
                if stamp_of(a) in stamps and any(
                        len(m.points) == 2 * len(STATIONS) for m in a.markers
                        if m.ns == "links"):
                    return a, stamps[stamp_of(a)]
            return None
        # overhead NYC and Boston about 30 sim s after the start: both links visible
        assert spin_until(probe, lambda: drawn() and all(f.msgs for f in fixes.values()),
                          60), (procs[0].output(), len(markers.msgs))
        for p in procs:
            assert p.alive(), p.output()
    finally:
        for p in procs:
            p.stop()

    last, eph_msg = drawn()
    same = [eph_msg]
    by_ns = {m.ns: m for m in last.markers if m.action == Marker.ADD and m.id == 0}
    assert {"earth", "satellites", "stations", "links"} <= set(by_ns)
    assert all(m.header.frame_id == "earth" for m in last.markers)
    assert by_ns["earth"].type == Marker.SPHERE and by_ns["earth"].scale.x == 2 * 6378137.0
    sat = np.array([[p.x, p.y, p.z] for p in by_ns["satellites"].points])
    np.testing.assert_allclose(sat, [same[0].satellites[0].position_ecef_m], rtol=0, atol=1e-6)
    stations = np.array([[p.x, p.y, p.z] for p in by_ns["stations"].points])
    want = [geodetic_to_ecef(math.radians(s["latitude_deg"]), math.radians(s["longitude_deg"]),
                             s.get("height_m", 0.0)) for s in STATIONS]
    np.testing.assert_allclose(sorted(map(tuple, stations)), sorted(map(tuple, want)), atol=1e-6)
    assert any(m.text == "ring_00" for m in last.markers if m.ns == "satellite_ids")
    for s in STATIONS:
        fix = fixes[s["id"]].msgs[-1]
        assert (fix.latitude, fix.longitude, fix.altitude) == \
            (s["latitude_deg"], s["longitude_deg"], s.get("height_m", 0.0))
        assert fix.header.frame_id == s["id"] and fix.status.status == fix.status.STATUS_FIX


#: What the Foxglove layout's panels read, by topic pattern: the ROS 2 type and the node the
#: default graph publishes it from.
LAYOUT_TOPICS = [(r"/markers", "visualization_msgs/msg/MarkerArray", "markers"),
                 (r"/ground_stations/\w+/fix", "sensor_msgs/msg/NavSatFix", "markers"),
                 (r"/stations/\w+/bell", "bellshadow_msgs/msg/BellTest", "bell_test"),
                 (r"/bell_tests", "bellshadow_msgs/msg/BellTestArray", "bell_test"),
                 (r"/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "markers")]

#: A probe node in its own process: waits (bounded) until every topic of argv[1] has a
#: publisher whose node the ROS graph names and a marker array was heard; prints each topic's
#: publishers (node, type) and the frames of the markers heard, as JSON.
PROBE = """
import json, sys, time
import rclpy
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray
topics, timeout_s = json.loads(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = Node("foxglove_layout_probe")
frames, heard = set(), []
def on_markers(msg):
    heard.append(1)
    frames.update(m.header.frame_id for m in msg.markers)
node.create_subscription(MarkerArray, "/markers", on_markers, 10)
def publishers():
    return {t: sorted({(i.node_name, i.topic_type) for i in node.get_publishers_info_by_topic(t)})
            for t in topics}
def named(pubs):   # a publisher's node is named once its discovery is complete
    return all(pubs.values()) and not any(n == "_NODE_NAME_UNKNOWN_" for v in pubs.values()
                                          for n, _ in v)
deadline = time.monotonic() + timeout_s
while time.monotonic() < deadline and not (heard and named(publishers())):
    rclpy.spin_once(node, timeout_sec=0.1)
print("PROBE " + json.dumps({"publishers": publishers(), "frames": sorted(frames),
                             "marker_arrays": len(heard)}), flush=True)
"""


def load_layout() -> dict:
    with open(os.path.join(REPO, "config", "foxglove_layout.json"), encoding="utf-8") as f:
        return json.load(f)


def layout_topics(layout) -> set:
    """Every topic a panel of ``layout`` reads."""
    out = set()
    for key, panel in layout["configById"].items():
        kind = key.split("!", 1)[0]
        if kind == "3D":
            out |= set(panel["topics"])
        elif kind == "map":
            out |= set(panel["topicColors"])
        elif kind == "Plot":
            out |= {re.split(r"[.{]", p["value"], maxsplit=1)[0] for p in panel["paths"]}
        elif kind == "RawMessages":
            out.add(panel["topicPath"].split(".", 1)[0])
        elif kind == "DiagnosticSummary":
            out.add(panel["topicToRender"])
        else:
            raise AssertionError(f"panel {key}: no rule for its topics in this test")
    return out


def default_links() -> list:
    """The link ids config/default.yaml's graph plans (the core's plan, no ROS)."""
    from bellshadow_ros.core.config import load_config
    from bellshadow_ros.core.earth.stations import station_from_dict
    from bellshadow_ros.core.graph.ephemeris import EphemerisModel
    from bellshadow_ros.core.graph.plan import plan_links
    cfg = load_config(os.path.join(REPO, "config", "default.yaml"))
    sats = EphemerisModel.from_config(cfg).constellation.ids
    stations = [station_from_dict(d) for d in cfg["ground_stations"]]
    return [spec.link_id for spec in plan_links(cfg["link_emulator"], sats, stations)]


def test_the_foxglove_s_plot_has_one_series_per_link_of_the_default_config():
    plot = next(v for k, v in load_layout()["configById"].items() if k.startswith("Plot!"))
    links = default_links()
    assert len(links) == 5
    assert sorted(p["label"] for p in plot["paths"]) == sorted(links)
    for p in plot["paths"]:
        # every test of the link once (its first station's topic, filtered to the link: the
        # batched data plane has no topic per link), stamped with its sim time
        station = p["label"].split("__")[1]
        assert p["value"] == f'/stations/{station}/bell{{link_id=="{p["label"]}"}}.s_mean', p
        assert p["enabled"] and p["timestampMethod"] == "headerStamp", p


def test_the_default_run_publishes_every_topic_of_the_foxglove_layout(tmp_path):
    """`bellshadow launch default.yaml` in a copy of the config folder, in a network namespace
    of its own (its recorder's fixed ports and its topics meet no other run), with a probe node
    in another process there: every topic the layout reads has a publisher of the type the
    panel reads, from the node that makes it, and the markers are in the 3D panel's display
    frame. The layout names no frame to follow (``followTf``), so it needs no /tf or /tf_static
    (tf2_msgs has no PyPI wheel): Foxglove's 3D panel makes a frame of every frame_id it sees,
    and every marker is in the one frame `earth`, which it then displays."""
    import shutil
    import signal
    import subprocess
    import sys

    from netns import LoopbackHost

    layout = load_layout()
    topics = layout_topics(layout)
    assert {"/markers", "/bell_tests", "/diagnostics", "/ground_stations/nyc/fix"} <= topics
    for topic in topics:
        assert sum(bool(re.fullmatch(p, topic)) for p, _, _ in LAYOUT_TOPICS) == 1, topic
    three_d = next(v for k, v in layout["configById"].items() if k.startswith("3D!"))
    assert "followTf" not in three_d and "/markers" in three_d["topics"]

    run_dir = tmp_path / "config"
    shutil.copytree(os.path.join(REPO, "config"), run_dir)
    host = LoopbackHost("fox")
    try:
        graph, graph_log = host.popen(
            [sys.executable, "-m", "bellshadow_ros.cli", "launch", "default.yaml"], run_dir,
            tmp_path / "launch.log")
        try:
            probe, probe_log = host.popen(
                [sys.executable, "-c", PROBE, json.dumps(sorted(topics)), "120"], tmp_path,
                tmp_path / "probe.log")
            try:
                probe.wait(timeout=180)
            finally:
                if probe.poll() is None:
                    os.kill(probe.pid, signal.SIGKILL)
                    probe.wait(timeout=10)
                probe_log.close()
        finally:
            if graph.poll() is None:
                os.kill(graph.pid, signal.SIGINT)       # the launcher stops its nodes
            try:
                graph.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(graph.pid, signal.SIGKILL)
                graph.wait(timeout=10)
            graph_log.close()
    finally:
        host.delete()
    launch_out = (tmp_path / "launch.log").read_text()
    probe_out = (tmp_path / "probe.log").read_text()
    assert "[launch] started markers (pid" in launch_out, launch_out[-3000:]
    line = next((x for x in probe_out.splitlines() if x.startswith("PROBE ")), None)
    assert line, (probe_out[-3000:], launch_out[-3000:])
    heard = json.loads(line.removeprefix("PROBE "))
    for topic in sorted(topics):
        _, type_, node = next(t for t in LAYOUT_TOPICS if re.fullmatch(t[0], topic))
        assert [node, type_] in heard["publishers"][topic], (topic, heard, launch_out[-3000:])
    assert heard["marker_arrays"] > 0 and heard["frames"] == ["earth"], heard
