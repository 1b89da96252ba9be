"""ephemeris: owns sim time, propagates the constellation, publishes link geometry and stations.

Publishes
  /clock                     rosgraph_msgs/Clock, sim time (time_scale sim seconds per wall second)
  constellation/ephemeris   bellshadow_msgs/Ephemeris, every 1/rate_hz sim seconds
  links/geometry            bellshadow_msgs/LinkGeometryArray, with every ephemeris: the
                            visible links (ephemeris.geometry_rows), the satellites covered
  links/geometry/shard<k>of<N>  the same, only the links shard k/N owns, for each such topic
                            that has readers (a link emulator shard's; core/shard.py)
  ground_stations           bellshadow_msgs/GroundStationArray, transient local, on change
  stations/<id>/passes      bellshadow_msgs/StationPasses, transient local: each station's
                            passes under way and ended, at the first sample and at every rise
                            or set (core/graph/passes.py)
  run_end                   rosgraph_msgs/Clock, transient local: the sim time the run ended at
                            (time.duration_s reached), once, just before this node exits
  /diagnostics               diagnostic_msgs/DiagnosticArray, once a wall second
Serves
  ground_stations/register  bellshadow_msgs/srv/RegisterGroundStation

Names are relative to the node's namespace (``bellshadow launch --namespace``).
Parameters: every key of the time, ephemeris, links and hardware sections; applied while
running: ``time.time_scale``, ``time.clock_rate_hz``, ``time.duration_s``; the rest read-only
(``ephemeris.rate_hz`` too: the link nodes' window span follows it).
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from bellshadow_msgs.msg import Ephemeris, GroundStationArray, LinkGeometryArray, StationPasses
from bellshadow_msgs.srv import RegisterGroundStation

from ..core.earth.stations import StationError
from ..core.graph.clock import CLOCK_STARTED_MARK, Publications, SimClock, StartGate
from ..core.graph.ephemeris import EphemerisModel
from ..core.graph.inputs import MAX_STATIONS
from ..core.graph.passes import PassTracker
from ..core.graph.plan import owned_satellites
from ..core.graph.registration import Registrations
from ..core.shard import WHOLE
from . import common
from .common.convert import (
    EARTH_FRAME,
    ephemeris_msg,
    links_msg,
    passes_msg,
    station_from_msg,
    stations_msg,
    time_msg,
)
from .common.diagnostics import ERROR, OK, WARN, clip, diagnostic_status, publish_diagnostics
from .common.names import TOPIC_RUN_END, geometry_shard, topic_link_geometry
from .common.params import ConfigParameters, load_node_config
from .common.run import run

#: A late tick (a busy machine) publishes the samples of this much wall time it missed, and
#: at least MIN_CATCH_UP of them; sim time is held back at the last of them (it runs slower
#: than time_scale), or with ephemeris.skip_when_behind the samples further behind are
#: skipped (and counted).
CATCH_UP_WALL_S = 0.25
MIN_CATCH_UP = 4
#: Wall seconds the end of the run may wait for its readers' acknowledgements (the state
#: and geometry published, then run_end).
RUN_END_ACK_S = 2.0
STATE_ACK_S = 10.0


class EphemerisNode(Node):

    def __init__(self):
        super().__init__("ephemeris")
        cfg = load_node_config(self, "constellation, stations, hardware, time")
        self.params = ConfigParameters(self, cfg, "ephemeris", apply=self._apply_parameter)
        cfg = self.cfg = self.params.cfg

        self.model = EphemerisModel.from_config(cfg)
        # JOIN and LEAVE; the config's stations cannot be removed from outside
        self.registrations = Registrations(self.model.registry, self.model.registry.ids,
                                           MAX_STATIONS)
        self.done = False
        self.exit_code = 0
        self.clock = None            # SimClock once the start gate opens
        ns = self.get_namespace().rstrip("/")
        expected = {f"{ns}/{n}" for n in cfg["launch"]["nodes"] if n != "ephemeris"}
        # with shards (--shard k/N), every shard of a sharded node kind (or the whole node)
        self.gate = StartGate(expected, cfg["time"]["start_wait_s"], shards=cfg["shard"].count)
        if cfg["time"]["start_wait_s"] <= 0:
            self.clock = SimClock(self.model.start_unix_ns, cfg["time"]["time_scale"])
        self.publications = Publications(self.model.start_unix_ns,
                                         skip=cfg["ephemeris"]["skip_when_behind"])
        self._clock_ns = self.model.start_unix_ns      # the last /clock published
        self.counts = {"ephemerides": 0, "registrations_accepted": 0,
                       "registrations_refused": 0, "skipped_publications": 0}
        self.last_refusal = ""
        self.not_propagated = []        # satellite ids SGP4 failed for at the last state
        self.passes, self.passes_pubs = PassTracker(), {}   # station id -> its publisher
        self._next_progress_s = 0.0

        self.clock_pub = self.create_publisher(Clock, common.TOPIC_CLOCK, common.CLOCK)
        self.run_end_pub = self.create_publisher(Clock, TOPIC_RUN_END, common.LATCHED)
        self.ephemeris_pub = self.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS,
                                                   common.RELIABLE)
        self.links_pub = self.create_publisher(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY,
                                               common.RELIABLE)
        # shard -> (publisher, its satellite ids): the whole topic, and each shard topic
        # found with readers (_follow_shard_readers)
        self.geometry_pubs = {WHOLE: (self.links_pub, None)}
        self._shards_looked_s = 0.0
        self.stations_pub = self.create_publisher(GroundStationArray,
                                                  common.TOPIC_GROUND_STATIONS, common.LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.create_service(RegisterGroundStation, common.SERVICE_REGISTER, self._on_register,
                            qos_profile=common.SERVICE)
        self._tick_timer = self.create_timer(1.0 / cfg["time"]["clock_rate_hz"], self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_stations()
        if self.clock is not None:
            self._log_start("at once")

    def _log_start(self, how: str) -> None:
        self.get_logger().info(
            f"{len(self.model.constellation)} satellites, {len(self.model.registry)} stations, "
            f"sim start {self.model.start_utc}, time scale {self.clock.time_scale:g} ({how}), "
            f"{CLOCK_STARTED_MARK}{self.clock.started_unix_s:.6f} s")

    def _open_gate(self) -> bool:
        """Start sim time once the start gate opens (:class:`StartGate`); True when running."""
        if self.clock is not None:
            return True
        self._follow_shard_readers(0.1)
        present = self._state_readers()
        readers = sum(self.count_subscribers(self.resolve_topic_name(topic_link_geometry(s)))
                      for s in self.geometry_pubs)
        matched = sum(pub.get_subscription_count() for pub, *_ in self.geometry_pubs.values())
        ready, how = self.gate.ready(present, readers, matched)
        if ready:
            self.clock = SimClock(self.model.start_unix_ns, self.params.cfg["time"]["time_scale"])
            self._log_start(how)
        return ready

    def _state_readers(self) -> set:
        """Fully qualified names of the nodes subscribed to the ephemerides or to a link
        geometry topic: every node of the graph reads one of them, and a node counts as
        present for the start gate only once it does (a node seen in the graph before its
        subscriptions exist, such as the recorder opening its sinks, would lose the first sim
        seconds)."""
        topics = [common.TOPIC_EPHEMERIS] + [topic_link_geometry(s) for s in self.geometry_pubs]
        out = set()
        for topic in topics:
            for info in self.get_subscriptions_info_by_topic(self.resolve_topic_name(topic)):
                out.add(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
        return out

    def _follow_shard_readers(self, every_s: float) -> None:
        """A publisher for each per-shard geometry topic (``links/geometry/shard<k>of<N>``) the
        graph shows in this namespace (its readers: link emulator shards), looked for at most
        every ``every_s`` wall seconds."""
        now = time.monotonic()
        if now - self._shards_looked_s < every_s:
            return
        self._shards_looked_s = now
        ns = self.get_namespace()
        for name, _ in self.get_topic_names_and_types():
            shard = geometry_shard(name, ns)
            if shard is None or shard in self.geometry_pubs:
                continue
            pub = self.create_publisher(LinkGeometryArray, topic_link_geometry(shard),
                                        common.RELIABLE)
            owned = owned_satellites(self.cfg, shard)
            self.geometry_pubs[shard] = (pub, np.array(sorted(owned), dtype=object))
            self.get_logger().info(f"{self.resolve_topic_name(topic_link_geometry(shard))}: "
                                   f"geometry of shard {shard}'s {len(owned)} satellites")

    # ------------------------------------------------------------------ sim time
    def sim_now_ns(self) -> int:
        """Sim time, ns; ``start_utc`` while the start gate is closed."""
        return self.clock.now_ns() if self.clock is not None else self.model.start_unix_ns

    def _apply_parameter(self, name: str, value) -> None:
        """A live parameter set (validated): time scale and duration at the next tick, the
        /clock rate by a new timer."""
        if name == "time.time_scale" and self.clock is not None:
            self.clock.set_time_scale(value)
        elif name == "time.clock_rate_hz":
            self.destroy_timer(self._tick_timer)
            self._tick_timer = self.create_timer(1.0 / value, self._tick)

    def _tick(self) -> None:
        if not self._open_gate():       # sim time held at start_utc: /clock says so
            self.clock_pub.publish(Clock(clock=time_msg(self.sim_now_ns())))
            return
        duration_s = self.params.cfg["time"]["duration_s"]
        end_ns = self.model.start_unix_ns + round(duration_s * 1e9) if duration_s > 0 else None
        now_ns = self.sim_now_ns()
        if end_ns is not None:           # the run ends at start + duration exactly
            now_ns = min(now_ns, end_ns)
        rate_hz = self.cfg["ephemeris"]["rate_hz"]
        step_ns = int(1e9 / rate_hz)
        catch_up = max(MIN_CATCH_UP, int(CATCH_UP_WALL_S * self.clock.time_scale * rate_hz))
        due = self.publications.due(now_ns, step_ns, catch_up)
        if self.publications.behind and not self.publications.skip:
            # cannot keep up: sim time waits at the last sample published (never goes back)
            now_ns = self.clock.hold(max(due[-1], self._clock_ns))
        self._clock_ns = now_ns
        self.clock_pub.publish(Clock(clock=time_msg(now_ns)))   # never before a stamp sent
        for stamp_ns in due:
            self._publish_state(stamp_ns)
        self.counts["skipped_publications"] = self.publications.skipped
        elapsed_s = (now_ns - self.model.start_unix_ns) / 1e9
        progress_step_s = duration_s / 10 if duration_s > 0 else 60.0
        if elapsed_s >= self._next_progress_s:
            total = f" of {duration_s:g} s" if duration_s > 0 else ""
            self.get_logger().info(f"sim time +{elapsed_s:.0f} s{total}, "
                                   f"{self.counts['ephemerides']} ephemerides published")
            self._next_progress_s += progress_step_s
        if end_ns is not None and now_ns >= end_ns:
            self.get_logger().info(f"sim duration {duration_s:g} s reached; stopping")
            self._announce_end(now_ns)
            self.done = True

    def _announce_end(self, now_ns: int) -> None:
        """The end of the run on ``run_end``, once the state and geometry published have been
        acknowledged (at most STATE_ACK_S: the link nodes finish their windows up to the end
        with them), held until every reader has it (at most RUN_END_ACK_S: this process exits
        next)."""
        deadline = time.monotonic() + STATE_ACK_S
        pubs = [self.ephemeris_pub] + [pub for pub, *_ in self.geometry_pubs.values()]
        unacked = [pub.topic_name for pub in pubs if not pub.wait_for_all_acked(
            Duration(nanoseconds=max(0, int((deadline - time.monotonic()) * 1e9))))]
        if unacked:
            self.get_logger().warning(f"{', '.join(unacked)}: not every reader acknowledged "
                                      f"the last samples within {STATE_ACK_S:g} s")
        self.run_end_pub.publish(Clock(clock=time_msg(now_ns)))
        if not self.run_end_pub.wait_for_all_acked(Duration(seconds=RUN_END_ACK_S)):
            self.get_logger().warning(f"run_end: not every reader acknowledged the end of the "
                                      f"run within {RUN_END_ACK_S:g} s")

    def _publish_state(self, unix_ns: int) -> None:
        state, links = self.model.at_unix_ns(unix_ns)
        lost = [sid for sid, ok in zip(state.ids, state.ok) if not ok]
        if lost != self.not_propagated:
            if lost:
                self.get_logger().error(
                    f"SGP4 cannot propagate {len(lost)} of {len(state.ids)} satellites at sim "
                    f"{unix_ns / 1e9:.0f} s (decayed or invalid orbits): {', '.join(lost[:10])}"
                    f"{' ...' if len(lost) > 10 else ''}; they have no state and no links")
            self.not_propagated = lost
        self.ephemeris_pub.publish(ephemeris_msg(state, self.model.constellation.satellites,
                                                 unix_ns))
        rows = links if self.cfg["ephemeris"]["geometry_rows"] == "all" else \
            links.subset(links.visible)
        covered = [sid for sid, ok in zip(state.ids, state.ok) if ok]
        end_a = None
        for pub, owned in self.geometry_pubs.values():
            if pub.get_subscription_count() == 0:      # nobody reads it: nothing to convert
                continue
            if owned is None:
                pub.publish(links_msg(rows, unix_ns, covered))
                continue
            if end_a is None:
                end_a = np.array(rows.end_a, dtype=object)
            pub.publish(links_msg(rows.subset(np.isin(end_a, owned)), unix_ns,
                                  sorted(set(covered).intersection(owned.tolist()))))
        for sid, p in self.passes.update(unix_ns, links).items():
            if sid not in self.passes_pubs:
                self.passes_pubs[sid] = self.create_publisher(
                    StationPasses, common.topic_station_passes(sid), common.LATCHED)
            self.passes_pubs[sid].publish(passes_msg(p, EARTH_FRAME))
        self.counts["ephemerides"] += 1

    # ------------------------------------------------------------------ stations
    def _publish_stations(self) -> None:
        self.stations_pub.publish(stations_msg(self.model.registry, self.sim_now_ns()))

    def _on_register(self, request, response):
        try:
            if request.action == RegisterGroundStation.Request.JOIN:
                response.token, changed = self.registrations.join(
                    station_from_msg(request.station), request.token)
            elif request.action == RegisterGroundStation.Request.LEAVE:
                self.registrations.leave(request.station.id, request.token)
                response.token, changed = "", True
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
        sid = request.station.id
        if not changed:          # its answer was lost, and it asked again with its token
            self.get_logger().info(f"station {sid!r}: its JOIN again, with its token: "
                                   "accepted, nothing changed")
            return response
        self.counts["registrations_accepted"] += 1
        verb = "joined" if request.action == RegisterGroundStation.Request.JOIN else "left"
        self.get_logger().info(f"station {sid!r} {verb}")
        self._publish_stations()
        return response

    def _publish_diagnostics(self) -> None:
        self._follow_shard_readers(1.0)
        values = dict(self.counts, stations=len(self.model.registry),
                      satellites=len(self.model.constellation),
                      sim_time_s=f"{self.sim_now_ns() / 1e9:.3f}",
                      time_scale=self.params.cfg["time"]["time_scale"],
                      sim_time_started=self.clock is not None,
                      last_refusal=self.last_refusal)
        values["satellites_not_propagated"] = len(self.not_propagated)
        held_s = self.clock.held_back_ns / 1e9 if self.clock is not None else 0.0
        values.update(skip_when_behind=self.publications.skip,
                      sim_time_held_back_s=f"{held_s:.3f}")
        level = WARN if self.counts["skipped_publications"] or self.publications.behind else OK
        message = ("falling behind: publications skipped" if self.counts["skipped_publications"]
                   else f"falling behind: sim time runs slower than time_scale ({held_s:.1f} s "
                        "held back so far)" if self.publications.behind else "ok")
        if self.clock is None:
            message = (f"sim time held at start for {self.gate.waited_s():.1f} s: waiting for "
                       "the nodes and the readers of the link geometry")
        if self.not_propagated:
            n, lost = len(self.model.constellation), self.not_propagated
            # none left to publish is an error of the graph; some lost, a warning
            level = ERROR if len(lost) == n else max(level, WARN)
            message = (f"SGP4 cannot propagate {len(lost)} of {n} satellites (decayed or "
                       f"invalid orbits): {clip(', '.join(lost), 120)}")
        # stamped in sim time, as every node of the graph stamps its diagnostics
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "ephemeris", level, message, values)],
            time_msg(self.sim_now_ns()))


def main(args=None) -> int:
    return run(EphemerisNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
