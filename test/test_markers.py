"""The markers node: the graph in standard types (visualization_msgs/MarkerArray in frame
`earth`, sensor_msgs/NavSatFix per station) that RViz and Foxglove display, and the Foxglove
layout that shows them."""

from __future__ import annotations

import json
import math
import os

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


def test_the_foxglove_layout_shows_topics_the_graph_publishes():
    with open(os.path.join(REPO, "config", "foxglove_layout.json"), encoding="utf-8") as f:
        layout = json.load(f)
    panels = layout["configById"]
    three_d = next(v for k, v in panels.items() if k.startswith("3D!"))
    assert three_d["followTf"] == "earth" and "/markers" in three_d["topics"]
    text = json.dumps(layout)
    for topic in ("/markers", "/bell_tests", "/ground_stations/nyc/fix", "/diagnostics"):
        assert topic in text, topic
