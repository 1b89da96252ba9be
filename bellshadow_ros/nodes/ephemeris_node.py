"""ephemeris: owns sim time, propagates the constellation, publishes link geometry and stations.

Publishes
  /clock                     rosgraph_msgs/Clock, sim time (time_scale sim seconds per wall second)
  /constellation/ephemeris   bellshadow_msgs/Ephemeris, every 1/rate_hz sim seconds
  /links/geometry            bellshadow_msgs/LinkGeometryArray, with every ephemeris
  /ground_stations           bellshadow_msgs/GroundStationArray, transient local, on change
  /diagnostics               diagnostic_msgs/DiagnosticArray, once a wall second
Serves
  /ground_stations/register  bellshadow_msgs/srv/RegisterGroundStation
"""

from __future__ import annotations

import hmac
import secrets

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from bellshadow_msgs.msg import Ephemeris, GroundStationArray, LinkGeometryArray
from bellshadow_msgs.srv import RegisterGroundStation

from ..core.earth.stations import StationError
from ..core.graph.clock import Publications, SimClock
from ..core.graph.ephemeris import EphemerisModel
from ..core.graph.inputs import MAX_STATIONS
from . import common
from .common.convert import ephemeris_msg, links_msg, station_from_msg, stations_msg, time_msg
from .common.diagnostics import OK, WARN, clip, diagnostic_status, publish_diagnostics
from .common.params import float_param, load_node_config
from .common.run import run


class EphemerisNode(Node):

    def __init__(self):
        super().__init__("ephemeris")
        cfg = load_node_config(self, "constellation, stations, hardware, time")
        self.declare_parameter("rate_hz", cfg["ephemeris"]["rate_hz"], float_param(
            "ephemeris and link-geometry publications per sim second", 1e-3, 100.0))
        self.declare_parameter("time_scale", cfg["time"]["time_scale"], float_param(
            "sim seconds per wall second (1: real time)", 1e-3, 1e5))
        self.declare_parameter("clock_rate_hz", cfg["time"]["clock_rate_hz"], float_param(
            "/clock publications per wall second", 1.0, 1000.0))
        self.declare_parameter("duration_s", cfg["time"]["duration_s"], float_param(
            "sim seconds to run before the node exits with code 0; 0: unbounded", 0.0, 1e9))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.model = EphemerisModel.from_config(cfg)
        self.configured = set(self.model.registry.ids)   # cannot be removed from outside
        self.tokens = {}             # registered station id -> the token its JOIN returned
        self.done = False
        self.exit_code = 0
        self.clock = SimClock(self.model.start_unix_ns, self.get_parameter("time_scale").value)
        self.publications = Publications(self.model.start_unix_ns)
        self.counts = {"ephemerides": 0, "registrations_accepted": 0,
                       "registrations_refused": 0, "skipped_publications": 0}
        self.last_refusal = ""
        self._next_progress_s = 0.0

        self.clock_pub = self.create_publisher(Clock, common.TOPIC_CLOCK, common.CLOCK)
        self.ephemeris_pub = self.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS,
                                                   common.RELIABLE)
        self.links_pub = self.create_publisher(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY,
                                               common.RELIABLE)
        self.stations_pub = self.create_publisher(GroundStationArray,
                                                  common.TOPIC_GROUND_STATIONS, common.LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.create_service(RegisterGroundStation, common.SERVICE_REGISTER, self._on_register,
                            qos_profile=common.SERVICE)
        self.create_timer(1.0 / self.get_parameter("clock_rate_hz").value, self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_stations()
        self.get_logger().info(
            f"{len(self.model.constellation)} satellites, {len(self.model.registry)} stations, "
            f"sim start {self.model.start_utc}, time scale {self.clock.time_scale:g}")

    # ------------------------------------------------------------------ sim time
    def sim_now_ns(self) -> int:
        return self.clock.now_ns()

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "time_scale":
                self.clock.set_time_scale(p.value)
        return SetParametersResult(successful=True)

    def _tick(self) -> None:
        now_ns = self.sim_now_ns()
        self.clock_pub.publish(Clock(clock=time_msg(now_ns)))
        step_ns = int(1e9 / self.get_parameter("rate_hz").value)
        for stamp_ns in self.publications.due(now_ns, step_ns):
            self._publish_state(stamp_ns)
        self.counts["skipped_publications"] = self.publications.skipped
        duration_s = self.get_parameter("duration_s").value
        elapsed_s = (now_ns - self.model.start_unix_ns) / 1e9
        progress_step_s = duration_s / 10 if duration_s > 0 else 60.0
        if elapsed_s >= self._next_progress_s:
            total = f" of {duration_s:g} s" if duration_s > 0 else ""
            self.get_logger().info(f"sim time +{elapsed_s:.0f} s{total}, "
                                   f"{self.counts['ephemerides']} ephemerides published")
            self._next_progress_s += progress_step_s
        if duration_s > 0 and elapsed_s >= duration_s:
            self.get_logger().info(f"sim duration {duration_s:g} s reached; stopping")
            self.done = True

    def _publish_state(self, unix_ns: int) -> None:
        state, links = self.model.at_unix_ns(unix_ns)
        self.ephemeris_pub.publish(ephemeris_msg(state, self.model.constellation.satellites,
                                                 unix_ns))
        self.links_pub.publish(links_msg(links, unix_ns))
        self.counts["ephemerides"] += 1

    # ------------------------------------------------------------------ stations
    def _publish_stations(self) -> None:
        self.stations_pub.publish(stations_msg(self.model.registry, self.sim_now_ns()))

    def _on_register(self, request, response):
        try:
            if request.action == RegisterGroundStation.Request.JOIN:
                if len(self.model.registry) >= MAX_STATIONS:
                    raise StationError("id", f"the registry is full ({MAX_STATIONS} stations)")
                self.model.registry.join(station_from_msg(request.station))
                response.token = self.tokens[request.station.id] = secrets.token_hex(16)
            elif request.action == RegisterGroundStation.Request.LEAVE:
                sid = request.station.id
                if sid in self.configured:
                    raise StationError("id", f"station {clip(sid, 64)!r} is "
                                             "configured: a registration cannot remove it")
                if sid not in self.tokens:
                    raise StationError("id", f"station {clip(sid, 64)!r} is not registered")
                if not hmac.compare_digest(request.token.encode("utf-8", "replace"),
                                           self.tokens[sid].encode()):
                    raise StationError("token", f"does not match the token of station "
                                                f"{clip(sid, 64)!r}'s JOIN: only its registrant "
                                                "can remove it")
                self.model.registry.leave(sid)
                del self.tokens[sid]
            else:
                raise StationError("action", f"{request.action} is neither JOIN (0) nor LEAVE (1)")
        except StationError as e:
            response.accepted = False
            response.token = ""
            response.reason = clip(f"station.{e.field}: {e.reason}"
                                   if e.field not in ("action", "token") else str(e))
            self.counts["registrations_refused"] += 1
            self.last_refusal = response.reason
            self.get_logger().warning(f"registration refused: {response.reason}")
            return response
        response.accepted = True
        response.reason = ""
        self.counts["registrations_accepted"] += 1
        verb = "joined" if request.action == RegisterGroundStation.Request.JOIN else "left"
        self.get_logger().info(f"station {request.station.id!r} {verb}")
        self._publish_stations()
        return response

    def _publish_diagnostics(self) -> None:
        values = dict(self.counts, stations=len(self.model.registry),
                      satellites=len(self.model.constellation),
                      sim_time_s=f"{self.sim_now_ns() / 1e9:.3f}", time_scale=self.clock.time_scale,
                      last_refusal=self.last_refusal)
        level = WARN if self.counts["skipped_publications"] else OK
        message = ("falling behind: publications skipped" if level else "ok")
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "ephemeris", level, message, values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run(EphemerisNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
