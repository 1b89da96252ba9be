"""markers: the graph in standard message types, for RViz, Foxglove and other ROS 2 tools.

Subscribes (from the ephemeris only, common.sources)
  constellation/ephemeris        bellshadow_msgs/Ephemeris
  links/geometry                 bellshadow_msgs/LinkGeometryArray
  ground_stations                bellshadow_msgs/GroundStationArray (transient local)
Publishes
  markers                        visualization_msgs/MarkerArray in frame ``earth`` (ECEF, m):
                                 the Earth, the satellites, the stations and the visible
                                 satellite-station links, with every ephemeris
  ground_stations/<id>/fix       sensor_msgs/NavSatFix (WGS84), transient local, per station,
                                 on every change of the stations
  /diagnostics                   once a wall second

Names are relative to the node's namespace. Parameters: every key of the sources section,
read-only. In ``launch.nodes`` by default and in ``config/default.yaml``'s, for RViz and
Foxglove (``config/foxglove_layout.json``, whose 3D display frame is ``earth``: Foxglove makes
the frame from the markers' ``frame_id``, no ``/tf`` needed).
"""

from __future__ import annotations

import math
import time

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import NavSatFix, NavSatStatus
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from bellshadow_msgs.msg import Ephemeris, GroundStationArray, LinkGeometryArray

from ..core.earth.geometry import geodetic_to_ecef
from . import common
from .common.convert import GeometryReader, stations_from_msg
from .common.diagnostics import WARN, Stats, diagnostic_status, publish_diagnostics, staleness
from .common.params import ConfigParameters, load_node_config
from .common.run import run, shutdown_safe
from .common.sources import Sources

FRAME = "earth"
EARTH_RADIUS_M = 6378137.0        # WGS84 equatorial radius: the Earth marker's size
SATELLITE_SIZE_M = 250e3          # drawn sizes, not physical ones
STATION_SIZE_M = 150e3
LINK_WIDTH_M = 20e3


def _color(r, g, b, a=1.0) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _points(xyz) -> list:
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in xyz]


class MarkersNode(Node):

    def __init__(self):
        super().__init__("markers")
        cfg = load_node_config(self, "sources")
        self.config = ConfigParameters(self, cfg, "markers")
        self.stats = Stats(self.get_logger())
        self.stations = {}            # id -> GroundStation (core)
        self.station_ecef = {}        # id -> ECEF position, m
        self.fix_pubs = {}            # id -> NavSatFix publisher
        self.visible = []             # (satellite id, station id) of the latest geometry
        self._heard = None
        self.markers_pub = self.create_publisher(MarkerArray, "markers", common.RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.sources = Sources(self, self.config.cfg["sources"])
        self.sources.subscribe(Ephemeris, common.TOPIC_EPHEMERIS, "ephemeris",
                               self._on_ephemeris, common.RELIABLE, self.stats.refuse,
                               "ephemeris")
        self.geometry = GeometryReader()    # raw: bytes rclpy cannot read are refused
        self.sources.subscribe(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, "ephemeris",
                               self._on_geometry, common.RELIABLE, self.stats.refuse, "geometry",
                               raw=True)
        self.sources.subscribe(GroundStationArray, common.TOPIC_GROUND_STATIONS, "ephemeris",
                               self._on_stations, common.LATCHED, self.stats.refuse, "stations")
        self.create_timer(1.0, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"markers in frame {FRAME} on "
                               f"{self.resolve_topic_name('markers')}")

    # ------------------------------------------------------------------ inputs
    @shutdown_safe
    def _on_stations(self, msg) -> None:
        stations = stations_from_msg(msg, self.stats.refuse)
        for sid in set(self.fix_pubs) - set(stations):          # left: release its topic
            self.destroy_publisher(self.fix_pubs.pop(sid))
        self.stations = stations
        self.station_ecef = {
            sid: geodetic_to_ecef(math.radians(st.latitude_deg), math.radians(st.longitude_deg),
                                  st.height_m) for sid, st in stations.items()}
        for sid, st in stations.items():
            if sid not in self.fix_pubs:
                self.fix_pubs[sid] = self.create_publisher(
                    NavSatFix, f"{common.TOPIC_GROUND_STATIONS}/{sid}/fix", common.LATCHED)
            fix = NavSatFix(latitude=st.latitude_deg, longitude=st.longitude_deg,
                            altitude=st.height_m,
                            position_covariance_type=NavSatFix.COVARIANCE_TYPE_UNKNOWN,
                            status=NavSatStatus(status=NavSatStatus.STATUS_FIX,
                                                service=NavSatStatus.SERVICE_GPS))
            fix.header.stamp = msg.header.stamp
            fix.header.frame_id = sid
            self.fix_pubs[sid].publish(fix)
        self.stats.add("station_updates")

    @shutdown_safe
    def _on_geometry(self, data: bytes) -> None:
        read = self.geometry.read(data, self.stats.refuse)
        if read is None:
            return
        cols, samples = read          # the visible rows only, not a LinkSample per link
        seen = (cols.link_ids[i] for i in np.flatnonzero(cols.visible))
        self.visible = [tuple(lid.split("__", 1)) for lid in seen
                        if lid in samples and lid.count("__") == 1]

    @shutdown_safe
    def _on_ephemeris(self, msg) -> None:
        self._heard = time.monotonic()
        sats = {}
        for s in msg.satellites:
            p = np.asarray(s.position_ecef_m, dtype=float)
            if p.shape == (3,) and np.all(np.isfinite(p)) and np.linalg.norm(p) < 1e9:
                sats[s.id] = p
            else:
                self.stats.refuse("ephemeris", f"satellite {s.id[:64]!r}: position_ecef_m "
                                               "not finite or beyond 1e9 m")
        self.markers_pub.publish(self._markers(msg.header.stamp, sats))
        self.stats.add("marker_arrays")

    # ------------------------------------------------------------------ markers
    def _marker(self, stamp, ns, kind, scale, color, points=()) -> Marker:
        m = Marker(ns=ns, id=0, type=kind, action=Marker.ADD, frame_locked=False,
                   lifetime=Duration(sec=0))
        m.header.stamp = stamp
        m.header.frame_id = FRAME
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = float(scale)
        m.color = color
        m.points = _points(points)
        return m

    def _markers(self, stamp, sats: dict) -> MarkerArray:
        earth = self._marker(stamp, "earth", Marker.SPHERE, 2 * EARTH_RADIUS_M,
                             _color(0.15, 0.3, 0.6, 0.6))
        satellites = self._marker(stamp, "satellites", Marker.SPHERE_LIST, SATELLITE_SIZE_M,
                                  _color(1.0, 0.85, 0.2), sats.values())
        stations = self._marker(stamp, "stations", Marker.SPHERE_LIST, STATION_SIZE_M,
                                _color(0.9, 0.2, 0.2), self.station_ecef.values())
        ends = [(sats[a], self.station_ecef[b]) for a, b in self.visible
                if a in sats and b in self.station_ecef]
        links = self._marker(stamp, "links", Marker.LINE_LIST, LINK_WIDTH_M,
                             _color(0.3, 1.0, 0.4, 0.8), [p for pair in ends for p in pair])
        labels = []
        for i, (sid, p) in enumerate(sorted(sats.items())):
            t = self._marker(stamp, "satellite_ids", Marker.TEXT_VIEW_FACING, 300e3,
                             _color(1, 1, 1))
            t.id, t.text = i, sid
            t.pose.position.x, t.pose.position.y, t.pose.position.z = (float(v) for v in p)
            labels.append(t)
        clear = Marker(ns="satellite_ids", action=Marker.DELETEALL)
        clear.header.frame_id = FRAME
        return MarkerArray(markers=[earth, satellites, stations, links, clear] + labels)

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        age = None if self._heard is None else time.monotonic() - self._heard
        level, message = staleness(self.resolve_topic_name(common.TOPIC_EPHEMERIS), age)
        if not level and self.stats.refused:
            level, message = WARN, f"inputs refused: {self.stats.last_refusal}"
        values = dict(self.stats.values(), stations=len(self.stations),
                      visible_links=len(self.visible))
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "markers", level, message or "ok", values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run(MarkersNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
