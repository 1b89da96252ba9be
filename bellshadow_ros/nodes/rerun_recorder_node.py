"""rerun_recorder: streams the graph to Rerun on the sim-time timeline (and optionally to MCAP).

Subscribes
  /constellation/ephemeris   bellshadow_msgs/Ephemeris
  /links/geometry            bellshadow_msgs/LinkGeometryArray
  /ground_stations           bellshadow_msgs/GroundStationArray (transient local)
  /bell_tests                bellshadow_msgs/BellTestArray
  /links/<id>/bell           bellshadow_msgs/BellTest (found by a topic scan every 2 wall s)
  /shadows/<scenario>        bellshadow_msgs/BellShadow, for each of config shadow.scenarios
Publishes
  /diagnostics               diagnostic_msgs/DiagnosticArray, once a wall second

Where the recording goes (config ``recorder.mode``, or parameter ``mode``): spawn | connect |
serve (gRPC + web viewer on 127.0.0.1) | save (.rrd) | auto (spawn with a display, else save +
serve). The .rrd is flushed and finalised when the node stops (SIGINT). Everything that is drawn
lives in :mod:`bellshadow_ros.viz`; this node only turns messages into arrays.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from bellshadow_msgs.msg import (
    BellShadow,
    BellTest,
    BellTestArray,
    Ephemeris,
    GroundStationArray,
    LinkGeometryArray,
)

from ..core.config import ConfigError
from ..viz import SceneRecorder
from ..viz.blueprint import default_blueprint
from ..viz.mcap_log import McapLog
from ..viz.sinks import MODES, open_sinks
from . import common
from .common.convert import time_ns
from .common.diagnostics import OK, WARN, diagnostic_status, publish_diagnostics
from .common.params import int_param, load_node_config, string_param
from .common.run import run


def _port(description: str):
    return int_param(description, 1, 65535, read_only=True)
_BELL_TYPE = "bellshadow_msgs/msg/BellTest"


def _type_name(msg_type) -> str:
    """ROS type name of a message class, e.g. ``bellshadow_msgs/msg/Ephemeris``."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _qos_yaml(qos) -> str:
    """rosbag2's offered_qos_profiles entry for a subscription's QoS (one profile)."""
    return ("- history: 1\n"
            f"  depth: {qos.depth}\n"
            f"  reliability: {int(qos.reliability)}\n"
            f"  durability: {int(qos.durability)}\n"
            "  deadline: {sec: 9223372036, nsec: 854775807}\n"
            "  lifespan: {sec: 9223372036, nsec: 854775807}\n"
            "  liveliness: 1\n"
            "  liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}\n"
            "  avoid_ros_namespace_conventions: false\n")


def _look_at(stations) -> tuple:
    """Latitude and longitude, degrees, the 3D camera starts over: the configured stations'
    mean direction (None, None without stations)."""
    if not stations:
        return None, None
    lat = np.radians([s["latitude_deg"] for s in stations])
    lon = np.radians([s["longitude_deg"] for s in stations])
    v = np.column_stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    x, y, z = v.mean(axis=0)
    return float(np.degrees(np.arctan2(z, np.hypot(x, y)))), float(np.degrees(np.arctan2(y, x)))


class RerunRecorderNode(Node):

    def __init__(self):
        super().__init__("rerun_recorder")
        cfg = self.cfg = load_node_config(self, "recorder and shadow sections")
        rc = cfg["recorder"]
        self.declare_parameter("mode", rc["mode"], string_param(
            "auto | spawn | connect | serve | save (auto: spawn with a display, else save+serve)"))
        self.declare_parameter("rrd_path", rc["rrd_path"], string_param(".rrd file (save mode)"))
        self.declare_parameter("connect_url", rc["connect_url"], string_param(
            "viewer gRPC URL (connect mode), e.g. rerun+http://127.0.0.1:9876/proxy"))
        self.declare_parameter("grpc_port", rc["grpc_port"], _port(
            "gRPC port on 127.0.0.1 (serve) or of the spawned viewer (spawn)"))
        self.declare_parameter("web_port", rc["web_port"], _port(
            "web viewer HTTP port on 127.0.0.1 (serve)"))
        self.declare_parameter("mcap_path", rc["mcap_path"] or "", string_param(
            "also record the graph's topics to this MCAP file; empty: off"))
        mode = self.get_parameter("mode").value
        if mode not in MODES:
            raise ConfigError(f"parameter mode: {mode!r} is not one of {', '.join(MODES)}")

        look_at = _look_at(cfg["ground_stations"])
        try:
            self.sinks = self._open_sinks(mode, look_at)
        except OSError as e:
            raise ConfigError(f"{cfg['_path']}: {e}") from None
        self.scene = SceneRecorder(self.sinks.rec, track_s=rc["track_s"],
                                   track_step_s=rc["track_step_s"])
        self.scene.start(look_at if look_at[0] is not None else None)
        self.mcap = None
        mcap_path = self.get_parameter("mcap_path").value
        if mcap_path:
            self.mcap = McapLog(mcap_path)

        self.counts = {"messages": 0, "errors": 0}
        self.last_error = ""
        self.newest_ns = 0
        self._lags_s = []
        self._busy_s = 0.0
        self._busy_t0 = time.monotonic()
        self._bell_topics: set[str] = set()
        self._subscribe(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE, self._on_ephemeris)
        self._subscribe(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE,
                        self._on_links)
        self._subscribe(GroundStationArray, common.TOPIC_GROUND_STATIONS, common.LATCHED,
                        self._on_stations, stream=False)
        self._subscribe(BellTestArray, common.TOPIC_BELL_TESTS, common.RELIABLE,
                        self._on_bell_tests)
        self.scenarios = list(cfg["shadow"]["scenarios"])
        for scenario in self.scenarios:
            self._subscribe(BellShadow, common.topic_shadow(scenario), common.RELIABLE,
                            self._on_shadow)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # timers run without /clock too
        self.create_timer(2.0, self._scan_bell_topics, clock=wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        part_s = rc["rrd_part_s"]
        if part_s > 0 and self.sinks.file_rec is not None:
            self.create_timer(part_s, self._next_part, clock=wall)
        for note in self.sinks.notes:
            self.get_logger().warning(note)
        self.get_logger().info(f"recording to Rerun: {self.sinks.describe()}"
                               + (f"; MCAP {mcap_path}" if mcap_path else ""))

    def _open_sinks(self, mode, look_at):
        return open_sinks(
            mode, rrd_path=self.get_parameter("rrd_path").value,
            connect_url=self.get_parameter("connect_url").value,
            grpc_port=self.get_parameter("grpc_port").value,
            web_port=self.get_parameter("web_port").value,
            blueprint=default_blueprint(*look_at),
            server_memory_limit=self.cfg["recorder"]["server_memory_limit"])

    # ------------------------------------------------------------------ wiring
    def _subscribe(self, msg_type, topic, qos, handler, stream: bool = True) -> None:
        """``stream``: a timed data stream (its lag behind /clock is measured), not state."""
        def callback(msg, topic=topic, handler=handler):
            t0 = time.perf_counter()
            try:
                handler(msg)
                self.counts["messages"] += 1
                # How far behind /clock the message's data was when handed to Rerun, sim s.
                now_ns, ns = self.get_clock().now().nanoseconds, time_ns(msg.header.stamp)
                if stream and now_ns and ns:
                    self._lags_s.append(((now_ns - ns) / 1e9, topic))
                self._busy_s += time.perf_counter() - t0
            except Exception as e:  # a bad message is reported, never stops the recording
                self.counts["errors"] += 1
                self.last_error = f"{topic}: {type(e).__name__}: {e}"
                self.get_logger().error(f"could not record a message: {self.last_error}")
        if self.mcap is not None:
            # A second, raw subscription: the CDR bytes as they came (no re-serialising).
            self.mcap.add_topic(topic, _type_name(msg_type), _qos_yaml(qos))
            self.create_subscription(msg_type, topic,
                                     lambda data, topic=topic: self.mcap.write(topic, data),
                                     qos, raw=True)
        self.create_subscription(msg_type, topic, callback, qos)

    def _scan_bell_topics(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name not in self._bell_topics and common.PER_LINK_BELL.match(name) \
                    and _BELL_TYPE in types:
                self._bell_topics.add(name)
                self._subscribe(BellTest, name, common.RELIABLE, self._on_bell_test)

    def _seen(self, stamp) -> int:
        """Note a message's sim time (the newest one seen)."""
        ns = time_ns(stamp)
        self.newest_ns = max(self.newest_ns, ns)
        return ns

    # ------------------------------------------------------------------ messages -> arrays
    def _on_ephemeris(self, msg: Ephemeris) -> None:
        sats = msg.satellites
        self.scene.ephemeris(
            self._seen(msg.header.stamp), [s.id for s in sats],
            np.array([s.position_ecef_m for s in sats], float).reshape(-1, 3),
            np.array([s.latitude_deg for s in sats], float),
            np.array([s.longitude_deg for s in sats], float))

    def _on_links(self, msg: LinkGeometryArray) -> None:
        links = msg.links
        self.scene.links(self._seen(msg.header.stamp), [link.link_id for link in links],
                         [link.end_a for link in links], [link.end_b for link in links],
                         [bool(link.visible) for link in links])

    def _on_stations(self, msg: GroundStationArray) -> None:
        st = msg.stations
        self.scene.stations(self._seen(msg.header.stamp), [s.id for s in st],
                            [s.latitude_deg for s in st], [s.longitude_deg for s in st],
                            [s.height_m for s in st])

    def _on_bell_test(self, t: BellTest, fallback_stamp=None) -> None:
        ns = time_ns(t.header.stamp)
        if ns == 0 and fallback_stamp is not None:
            ns = time_ns(fallback_stamp)
        self.newest_ns = max(self.newest_ns, ns)
        self.scene.bell_test(ns, t.link_id, t.s_mean, t.s_sigma, t.n_sigma, t.passed, t.qber,
                             t.coincidence_rate_hz)

    def _on_bell_tests(self, msg: BellTestArray) -> None:
        self._seen(msg.header.stamp)
        for t in msg.tests:
            self._on_bell_test(t, msg.header.stamp)

    def _on_shadow(self, msg: BellShadow) -> None:
        self.scene.shadow(self._seen(msg.header.stamp), msg.scenario or "unnamed",
                          list(msg.satellite_ids), np.asarray(msg.latitude_deg, float),
                          np.asarray(msg.longitude_deg, float), np.asarray(msg.s_mean, float),
                          np.asarray(msg.in_shadow, bool), np.asarray(msg.visible, bool),
                          msg.grid_step_deg, msg.shadow_area_m2, msg.visibility_area_m2)

    def _next_part(self) -> None:
        """Close the current .rrd part and go on in the next (bounded memory: rerun keeps an
        index entry per chunk in memory until a file is closed)."""
        path = self.sinks.next_part()
        self.scene.restate(self.sinks.file_rec)
        self.get_logger().info(f"recording part {self.sinks.part}: {path} (the previous part "
                               "is complete)")

    # ------------------------------------------------------------------ diagnostics, stop
    def _publish_diagnostics(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        lag_s = (now_ns - self.newest_ns) / 1e9 if self.newest_ns and now_ns else float("nan")
        lags, self._lags_s = self._lags_s, []
        t = time.monotonic()
        busy = self._busy_s / max(t - self._busy_t0, 1e-9)
        self._busy_s, self._busy_t0 = 0.0, t
        values = dict(self.counts, **{f"logged_{k}": v for k, v in self.scene.counts.items()},
                      sinks=self.sinks.describe(), lag_behind_sim_s=f"{lag_s:.3f}",
                      logged_lag_mean_s=f"{np.mean([x for x, _ in lags]):.3f}"
                      if lags else "nan",
                      logged_lag_max_s=f"{max(lags)[0]:.3f}" if lags else "nan",
                      logged_lag_max_topic=max(lags)[1] if lags else "",
                      busy_fraction=f"{busy:.3f}",
                      last_error=self.last_error)
        if self.mcap is not None:
            values["mcap_messages"] = self.mcap.count
        level = WARN if self.counts["errors"] else OK
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "recorder", level,
                                     "messages refused" if level else "ok", values)],
            self.get_clock().now().to_msg())

    def destroy_node(self):
        """Flush and finalise the .rrd (and the MCAP file) before the node goes away."""
        try:
            problems = self.sinks.close()
            if self.mcap is not None:
                self.mcap.close()
            for p in problems:
                self.get_logger().error(f"while closing the recording: {p}")
            self.get_logger().info(
                f"recorder stopped: {self.counts['messages']} messages recorded, "
                f"{self.counts['errors']} refused; {self.sinks.describe()}")
        finally:
            super().destroy_node()


def main(args=None) -> int:
    return run(RerunRecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
