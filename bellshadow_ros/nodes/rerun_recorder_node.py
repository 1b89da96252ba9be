"""rerun_recorder: streams the graph to Rerun on the sim-time timeline (and to a rosbag2 bag).

Subscribes
  constellation/ephemeris   bellshadow_msgs/Ephemeris
  links/geometry            bellshadow_msgs/LinkGeometryArray (raw: deserialised in the callback)
  ground_stations           bellshadow_msgs/GroundStationArray (transient local)
  bell_tests                bellshadow_msgs/BellTestArray (batched: to the bag only)
  links/<id>/bell           bellshadow_msgs/BellTest (found by a topic scan every 2 wall s)
  shadows/<scenario>        bellshadow_msgs/BellShadow, for each of config shadow.scenarios
  batches/bell              bellshadow_msgs/BellTestArray (link_emulator.data_plane batched:
                            each shard's, batches/shard<k>of<N>/bell), and for the bag its
                            batches/counts (bellshadow_msgs/LinkCountsBatch)
  with recorder.bag_path, for the bag only: /clock, /diagnostics, the window topics of each
  link as the emulators plan it (core.graph.plan: a count-mode link's links/<id>/counts; a
  click-mode link's links/<id>/clicks/<a|b> and links/<id>/counts, or their batch topics),
  any other per-link topic the scan finds (it then runs every 0.25 wall s), and
  link_emulator/windows_published (bellshadow_msgs/WindowTally: the windows each emulator
  published per topic; one it names and the recorder lacks is subscribed to at once)

The bag is recorded as rosbag2's recorder does it (:mod:`.common.bag_nodes`: raw
subscriptions of a node and thread of their own, each message logged at its header stamp). The
Rerun side may lag behind; the bag keeps up, and each window an emulator published (its tally) is in
it or counted as dropped (/diagnostics, the run summary). On SIGINT/SIGTERM the bag is finished
first (what its subscriptions hold, until every emulator's final tally is in and each window it
counts heard, or idle, bounded; what is queued, the MCAP footer, metadata.yaml), within a few
seconds; ``bellshadow launch`` stops the producers first, so that the recorder has their last
windows and final tallies.
Publishes
  /diagnostics               diagnostic_msgs/DiagnosticArray, once a wall second

Where the recording goes (``recorder.mode``): spawn | connect | serve (gRPC + web viewer on
127.0.0.1) | save (.rrd) | auto (spawn with a display, else save + serve); the .rrd is finalised
at the stop (SIGINT). What is drawn lives in :mod:`bellshadow_ros.viz`.

Names are relative to the node's namespace (``bellshadow launch --namespace``).
Parameters: every key of the recorder and shadow sections, read-only.
"""

from __future__ import annotations

import collections
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as Clock_

from bellshadow_msgs.msg import (
    BellShadow,
    BellTest,
    BellTestArray,
    Ephemeris,
    GroundStationArray,
    LinkCountsBatch,
    LinkGeometryArray,
    WindowTally,
)

from ..core.config import ConfigError, check_recording
from ..core.earth.stations import station_from_dict
from ..core.earth.time import utc_to_unix_ns
from ..core.graph.recording import (
    BAG_CLOSE_S,
    PlanFollower,
    RecorderStats,
    bag_stop_line,
    bag_values,
)
from ..core.graph.summary import RunSummary, summary_path
from ..core.physics.scenarios import BATCHED
from ..viz import SceneRecorder
from ..viz.bag import BagLog
from ..viz.bag import qos as bag_qos
from ..viz.blueprint import default_blueprint
from ..viz.camera import look_at_deg
from ..viz.sinks import open_sinks
from . import common
from .common.bag_nodes import BagNodes
from .common.convert import geometry_columns, stations_from_msg, time_ns
from .common.diagnostics import OK, WARN, diagnostic_status, publish_diagnostics
from .common.link_topics import LinkTopics
from .common.params import ConfigParameters, load_node_config
from .common.run import run


def _offered(qos):
    """The offered QoS of the graph's publisher of a topic read with ``qos`` (the same
    profile), as the bag stores it."""
    return bag_qos(reliable=qos.reliability == ReliabilityPolicy.RELIABLE,
                   transient_local=qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                   keep_all=qos.history == HistoryPolicy.KEEP_ALL, depth=qos.depth)


class RerunRecorderNode(LinkTopics, Node):
    #: destroy_node's work (bag, summary, .rrd and its compaction), for
    #: common.run.TeardownWatchdog: well past the launcher's RECORDER_FINISH_S
    stop_work_s = 120.0

    def __init__(self):
        super().__init__("rerun_recorder")
        cfg = load_node_config(self, "recorder and shadow sections")
        self.config = ConfigParameters(self, cfg, "rerun_recorder")
        cfg = self.cfg = self.config.cfg
        rc = cfg["recorder"]
        mode = rc["mode"]
        check_recording(cfg)     # an existing bag: refused before any file is opened

        look_at = look_at_deg(cfg["ground_stations"])
        try:
            self.sinks = self._open_sinks(mode, look_at)
        except OSError as e:
            raise ConfigError(f"{cfg['_path']}: {e}") from None
        self.scene = SceneRecorder(self.sinks.rec, track_s=rc["track_s"],
                                   track_step_s=rc["track_step_s"],
                                   max_plotted_links=rc["max_plotted_links"])
        self.scene.start(look_at if look_at[0] is not None else None)
        self.summary = RunSummary()        # written next to the recording when the node ends
        self.stats = RecorderStats()       # messages, errors, lags, busy fraction
        # with a bag, the summary is fed by the bag's thread (everything recorded), else here
        self._summaries = {BellTest: self._summarise_test, BellTestArray: self._summarise_tests,
                           BellShadow: self._summarise_shadow}
        self.bag = self.bag_nodes = None
        self._start_ns = utc_to_unix_ns(cfg["time"]["start_utc"])
        bag_path = rc["bag_path"]
        if bag_path:
            try:
                self.bag = BagLog(bag_path, fallback_ns=self._start_ns)
            except (FileExistsError, FileNotFoundError) as e:
                raise ConfigError(f"{cfg['_path']}: recorder.bag_path: {e}") from None
            self.bag_nodes = BagNodes(self, self.bag, self.stats.error)

        self.newest_ns = 0
        self._link_topics: set[str] = set()
        self._pending_topics: dict[str, str] = {}    # per-link topics to subscribe to, kind
        # the links the emulators plan (the same rule, core.graph.plan): their window topics
        self.plan = PlanFollower(cfg["link_emulator"])
        self._configured = {d["id"]: station_from_dict(d) for d in cfg["ground_stations"]}
        self._plan_stations = dict(self._configured)
        self._tally_topics = collections.deque()     # topics a tally named, from its thread
        self._subscribe(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE, self._on_ephemeris)
        # raw: bytes rclpy cannot read fail in _on_links (counted and logged), not in the take
        self._subscribe(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, common.RELIABLE,
                        self._on_links, raw=True)
        self._subscribe(GroundStationArray, common.TOPIC_GROUND_STATIONS, common.LATCHED,
                        self._on_stations, stream=False)
        self.batched = cfg["link_emulator"]["data_plane"] == BATCHED
        if self.batched:    # every test comes on batches/bell: /bell_tests to the bag only
            self._record(BellTestArray, common.TOPIC_BELL_TESTS, common.RELIABLE)
        else:
            self._subscribe(BellTestArray, common.TOPIC_BELL_TESTS, common.RELIABLE,
                            self._on_bell_tests)
        self.scenarios = list(cfg["shadow"]["scenarios"])
        for scenario in self.scenarios:
            self._subscribe(BellShadow, common.topic_shadow(scenario), common.RELIABLE,
                            self._on_shadow)
        # the batched data plane: every shard's count windows (the bag's) and tests
        for shard in (cfg["shard"].siblings() if self.batched else ()):
            self._subscribe(BellTestArray, common.topic_batches("bell", shard), common.VERDICTS,
                            self._on_bell_tests)
            self._record(LinkCountsBatch, common.topic_batches("counts", shard), common.STREAM)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        if self.bag is not None:      # the bag only: the clock and every node's diagnostics
            # a deep reader queue: /clock is published at clock_rate_hz, its history is 1
            self._record(Clock_, common.TOPIC_CLOCK,
                         QoSProfile(depth=1000, reliability=common.CLOCK.reliability,
                                    durability=common.CLOCK.durability), offered=common.CLOCK)
            self._record(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                         QoSProfile(depth=common.DIAGNOSTICS))
            self._record(WindowTally, common.TOPIC_WINDOW_TALLY, common.TALLY)
            self.bag_nodes.tallies(WindowTally, self.resolve_topic_name(
                common.TOPIC_WINDOW_TALLY), common.TALLY, self._on_tally)
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # timers run without /clock too
        # per-link topics appear with their links: scanned often when a bag records them
        self.create_timer(0.25 if self.bag is not None else 2.0, self._scan_link_topics,
                          clock=wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        part_s = rc["rrd_part_s"]
        if part_s > 0 and self.sinks.file_rec is not None:
            self.create_timer(part_s, self._next_part, clock=wall)
        for note in self.sinks.notes:
            self.get_logger().warning(note)
        self.get_logger().info(f"recording to Rerun: {self.sinks.describe()}"
                               + (f"; rosbag2 bag {self.bag.path}" if self.bag else ""))
        self._started = True

    def _open_sinks(self, mode, look_at):
        rc = self.cfg["recorder"]
        return open_sinks(
            mode, rrd_path=rc["rrd_path"], connect_url=rc["connect_url"],
            grpc_port=rc["grpc_port"], web_port=rc["web_port"],
            blueprint=default_blueprint(*look_at, playback_speed=self.cfg["time"]["time_scale"]),
            server_memory_limit=rc["server_memory_limit"], optimize=rc["optimize_rrd"])

    # ------------------------------------------------------------------ wiring
    def _subscribe(self, msg_type, topic, qos, handler, stream: bool = True,
                   raw: bool = False) -> None:
        """``stream``: a timed data stream (its lag behind /clock is measured), not state;
        ``raw``: ``handler`` takes the message's bytes and returns its stamp, ns."""
        def callback(msg, topic=topic, handler=handler):
            t0 = time.perf_counter()
            try:
                ns = handler(msg)
                # How far behind /clock the message's data was when handed to Rerun, sim s.
                now_ns, ns = (self.get_clock().now().nanoseconds,
                              ns if raw else time_ns(msg.header.stamp))
                self.stats.handled(time.perf_counter() - t0, (now_ns - ns) / 1e9
                                   if stream and now_ns and ns else None, topic)
            except Exception as e:  # a bad message is reported, never stops the recording
                self.stats.error(f"{topic}: {type(e).__name__}: {e}")
                self.get_logger().error(f"could not record a message: {self.stats.last_error}")
        self._record(msg_type, topic, qos, summarise=self._summaries.get(msg_type))
        self.create_subscription(msg_type, topic, callback, qos, raw=raw)

    def _record(self, msg_type, topic, qos, offered=None, summarise=None) -> None:
        """With a bag: a raw subscription of ``topic`` on the bag's node (read with ``qos``;
        its publishers offer ``offered``, default the same) whose CDR bytes go to the bag's
        writer as they came (no deserialising), logged at their header stamp (sim time).
        ``summarise``: the run summary's handler of the message (Bell tests and shadows are
        summarised from what the bag records, all of it, not from what Rerun got to)."""
        if self.bag is not None:
            self.bag_nodes.record(msg_type, self.resolve_topic_name(topic), qos,
                                  _offered(offered or qos), summarise)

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

    def _on_links(self, data: bytes) -> int:
        # bad bytes or columns of different lengths raise: counted and logged by _subscribe
        cols = geometry_columns(deserialize_message(data, LinkGeometryArray))
        if self.bag is not None:
            self._record_links(cols.link_ids, cols.satellite_ids)
        seen = np.flatnonzero(cols.visible).tolist()     # the links drawn
        self.newest_ns = max(self.newest_ns, cols.stamp_ns)
        self.scene.links(cols.stamp_ns, [cols.link_ids[i] for i in seen],
                         [cols.end_a[i] for i in seen], [cols.end_b[i] for i in seen],
                         [True] * len(seen))
        return cols.stamp_ns

    def _on_stations(self, msg: GroundStationArray) -> None:
        st = msg.stations
        if self.bag is not None:     # the link plan's stations (their modes: hardware ends)
            self._plan_stations = stations_from_msg(msg, lambda *_: None, self._configured)
        self.scene.stations(self._seen(msg.header.stamp), [s.id for s in st],
                            [s.latitude_deg for s in st], [s.longitude_deg for s in st],
                            [s.height_m for s in st])

    @staticmethod
    def _test_ns(t: BellTest, fallback_stamp=None) -> int:
        """A test's stamp, ns (a BellTestArray's stamp, ``fallback_stamp``, for one of 0)."""
        ns = time_ns(t.header.stamp)
        return time_ns(fallback_stamp) if ns == 0 and fallback_stamp is not None else ns

    def _on_bell_test(self, t: BellTest, fallback_stamp=None) -> None:
        ns = self._test_ns(t, fallback_stamp)
        self.newest_ns = max(self.newest_ns, ns)
        self.scene.bell_test(ns, t.link_id, t.s_mean, t.s_sigma, t.n_sigma, t.passed, t.qber,
                             t.coincidence_rate_hz, t.n_undefined_runs)
        if self.bag is None:
            self._summarise_test(t, fallback_stamp)

    def _summarise_test(self, t: BellTest, fallback_stamp=None) -> None:
        self.summary.bell_test(t.link_id, self._test_ns(t, fallback_stamp), t.passed, t.s_mean,
                               t.s_sigma, t.n_sigma, t.qber, t.n_undefined_runs)

    def _summarise_tests(self, msg: BellTestArray) -> None:
        for t in msg.tests:
            self._summarise_test(t, msg.header.stamp)

    def _summarise_shadow(self, msg: BellShadow) -> None:
        self.summary.shadow(msg.scenario or "unnamed", time_ns(msg.header.stamp),
                            msg.shadow_area_m2)

    def _on_bell_tests(self, msg: BellTestArray) -> None:
        self._seen(msg.header.stamp)
        for t in msg.tests:
            self._on_bell_test(t, msg.header.stamp)

    def _on_shadow(self, msg: BellShadow) -> None:
        ns = self._seen(msg.header.stamp)
        self.scene.shadow(ns, msg.scenario or "unnamed",
                          list(msg.satellite_ids), np.asarray(msg.latitude_deg, float),
                          np.asarray(msg.longitude_deg, float), np.asarray(msg.s_mean, float),
                          np.asarray(msg.in_shadow, bool), np.asarray(msg.visible, bool),
                          msg.grid_step_deg, msg.shadow_area_m2, msg.visibility_area_m2,
                          np.asarray(msg.pass_probability, float),
                          msg.expected_shadow_area_m2, msg.expected_shadow_area_sd_m2)
        if self.bag is None:
            self._summarise_shadow(msg)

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
        values = dict(self.stats.counts,
                      **{f"logged_{k}": v for k, v in self.scene.counts.items()},
                      sinks=self.sinks.describe(), lag_behind_sim_s=f"{lag_s:.3f}",
                      **self.stats.period_values(), last_error=self.stats.last_error)
        level, message = ((WARN, "messages refused") if self.stats.counts["errors"]
                          else (OK, "ok"))
        if self.bag is not None:
            values.update(bag_values(self.bag))
            if self.bag.dropped_messages and not level:
                level, message = WARN, "bag messages dropped (writer queue full)"
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "recorder", level, message, values)],
            self.get_clock().now().to_msg())

    def destroy_node(self):
        """Finish the bag (first: what its subscriptions hold, the queue, the MCAP footer,
        metadata.yaml), write the run summary, then flush and finalise the .rrd (a node
        whose start-up was refused has none of them: nothing to close)."""
        if getattr(self, "sinks", None) is None:
            super().destroy_node()
            return
        problems = []
        t0 = time.monotonic()
        try:
            if getattr(self, "bag", None) is not None:
                try:
                    if getattr(self, "bag_nodes", None) is not None:
                        self.bag_nodes.stop()
                    self.bag.close(timeout_s=BAG_CLOSE_S)
                    windows = self.bag.window_counts()
                    tally = self.bag.tally_state
                    self.summary.bag(self.bag.path, self.bag.count, self.bag.dropped_messages,
                                     windows, tally=tally == "final",
                                     tally_heard=tally != "none")
                    self.get_logger().info(bag_stop_line(self.bag.path, self.bag.count, windows,
                                                         tally, time.monotonic() - t0))
                except Exception as e:  # noqa: BLE001 - report, then go on closing
                    problems.append(f"bag: {type(e).__name__}: {e}")
            if not getattr(self, "_started", False):   # refused at start-up, after the sinks
                problems += self.sinks.close()
                for p in problems:
                    self.get_logger().error(f"while closing the recording: {p}")
                return
            try:     # before the .rrd is closed (compacting it may take a while)
                path = summary_path(self.sinks.rrd_path or self.cfg["recorder"]["rrd_path"])
                self.summary.write(path)
                self.get_logger().info(f"run summary: {path}")
            except (OSError, ValueError) as e:
                problems.append(f"run summary: {type(e).__name__}: {e}")
            problems += self.sinks.close()
            for p in problems:
                self.get_logger().error(f"while closing the recording: {p}")
            for path, before, after in self.sinks.optimized:
                self.get_logger().info(f"{path}: chunks compacted, {before / 1e6:.1f} MB -> "
                                       f"{after / 1e6:.1f} MB")
            self.get_logger().info(
                f"recorder stopped: {self.stats.counts['messages']} messages recorded, "
                f"{self.stats.counts['errors']} refused; {self.sinks.describe()}")
        finally:
            if getattr(self, "bag_nodes", None) is not None:
                self.bag_nodes.destroy()
            super().destroy_node()


def main(args=None) -> int:
    return run(RerunRecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
