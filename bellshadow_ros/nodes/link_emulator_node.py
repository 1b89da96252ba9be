"""link_emulator: emulates the photon pairs of every visible link of its share of satellites.

On sim time (use_sim_time; /clock from ephemeris). Window k of the schedule
(:class:`core.graph.schedule.WindowSchedule`) is emulated once sim time has passed its end and a
geometry sample at or after its start has arrived; its link state is interpolated between the
two samples around its start, its generator derived from (seed, link id, k): every window is
reproducible by the library alone.

Subscribes
  links/geometry              bellshadow_msgs/LinkGeometryArray (shard k/N of N > 1:
                               links/geometry/shard<k>of<N>, only the links it owns)
  ground_stations             bellshadow_msgs/GroundStationArray (transient local)
Publishes
  links/<id>/counts           bellshadow_msgs/CoincidenceCounts, count-mode links, per window
  batches/counts              bellshadow_msgs/LinkCountsBatch instead (link_emulator.data_plane
                               batched; shard k/N: batches/shard<k>of<N>/counts): every count
                               link's windows of a processing step in one message
  links/<id>/clicks/<a|b>     bellshadow_msgs/DetectorClicks, click-mode links, per window and
                               emulated end (ends at hardware-in-the-loop stations are not)
  links/<id>/clicks_batch/<a|b>  bellshadow_msgs/DetectorClicksBatch instead, when
                               link_emulator.click_batch_windows N > 1: up to N consecutive
                               windows a message (fewer at a gap or the end of a step)
  links/<id>/emulated_clicks/<a|b>  bellshadow_msgs/DetectorClicks, per window, of a click
                               link's hardware-in-the-loop end while something reads it: the
                               clicks the emulator draws for that end and the graph does not
                               use (a stand-in telescope, examples/ground_station_client.py)
  link_emulator/windows_published  bellshadow_msgs/WindowTally, transient local: the windows
                               published per window topic so far, once a wall second and, final,
                               at the stop (held for its readers, at most TALLY_ACK_S)
  /diagnostics                 diagnostic_msgs/DiagnosticArray, once a wall second

Names are relative to the node's namespace (``bellshadow launch --namespace``).
Parameters: every key of the link_emulator, bell, hardware, ephemeris and sources sections
and ``seed`` (``link_emulator.satellite_ids``: this emulator's share), read-only.
"""

from __future__ import annotations

import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from bellshadow_msgs.msg import GroundStationArray, LinkGeometryArray, WindowTally

from ..core.config import ConfigError
from ..core.config.crossref import waiting_stations
from ..core.graph.count_plane import BracketRows
from ..core.graph.emulation import (
    READER_WAIT_S,
    ClickBatches,
    ReaderWait,
    WindowLedger,
    finish_until,
    unusable_links,
    windows_left,
)
from ..core.graph.inputs import future_problem
from ..core.graph.link_state import GeometryHistory, SunBackgrounds, window_budget
from ..core.graph.plan import MODE_CLICK, MODE_COUNT, LinkPlanner, parse_pairs, share_of
from ..core.graph.window import PhysicsParams, click_window, count_windows
from ..core.physics.channel import hardware_from_config
from ..core.physics.scenarios import BATCHED
from ..core.shard import is_shard_of
from . import common
from .common.convert import GeometryReader, configured_inputs, stations_from_msg
from .common.diagnostics import (
    OK,
    WARN,
    Stats,
    diagnostic_status,
    publish_diagnostics,
    staleness,
)
from .common.emulated import (
    CountsOut,
    WindowPublishers,
    hardware_ends,
    planned_topics,
    send_click_batch,
    tally_msg,
)
from .common.held import consumer_reads
from .common.names import topic_link_geometry
from .common.params import load_link_config
from .common.run import run, shutdown_safe
from .common.sources import Sources
from .common.windows import clicks_msg

HISTORY = 600  # geometry samples kept (the emulator may lag this many samples behind)
STEP_BUDGET_S = 0.05  # wall time one processing step may take before it yields
CHUNK_WINDOWS = 30   # windows emulated together (a count-mode link's draws at once)
WINDOWS_ACK_S = 4.0  # wall time the stop waits (at most) for the readers of the windows sent
#: and for the final tally's, from its publication at the stop (within EMULATOR_FINISH_S; it
#: ends once every reader has it): a recorder flooded with windows took over 4 + 8 s.
TALLY_ACK_S = 20.0
#: The node that consumes a link's windows (the launcher's names), by topic kind.
CONSUMERS = {"counts": "bell_test", "clicks": "coincidence"}


class LinkEmulatorNode(Node):
    stop_work_s = TALLY_ACK_S    # what destroy_node may wait (common.run.TeardownWatchdog)

    def __init__(self):
        super().__init__("link_emulator")
        cfg, self.schedule = load_link_config(self, "link_emulator")
        le = dict(cfg["link_emulator"])
        try:
            for key in ("double_downlink_pairs", "swap_pairs"):
                parse_pairs(le[key], f"link_emulator.{key}")
        except ValueError as e:
            raise ConfigError(f"{cfg['_path']}: {e}") from None
        self.le = le
        self.cfg = cfg
        self.seed = cfg["seed"]
        self.hw = hardware_from_config(cfg)
        self.sat_background_rate_hz = cfg["hardware"]["sat_background_rate_hz"]
        self.sun = (SunBackgrounds(cfg["background"]["day_rate_hz"])
                    if cfg["background"]["model"] == "sun" else None)
        self.phys = PhysicsParams.from_config(cfg)
        self.max_windows = le["max_windows_per_tick"]
        self.batch_windows = le["click_batch_windows"]
        # windows emulated together: whole batches (CHUNK_WINDOWS for per-window messages)
        self.chunk_windows = -(-CHUNK_WINDOWS // self.batch_windows) * self.batch_windows
        self.batches = ClickBatches(self.batch_windows)   # (link id, end) -> held windows

        self.stats = Stats(self.get_logger())
        self.share = share_of(cfg, le["satellite_ids"] or None)   # with the config's shard
        self.planner = LinkPlanner(le, cfg["bell"]["key_settings"], share=self.share)
        self.satellites, self.configured = configured_inputs(cfg)
        self.planner.set_stations(self.configured)    # /ground_stations keeps them all
        waiting = waiting_stations(cfg)
        if waiting:
            self.get_logger().info(f"config names stations not configured here: {waiting}; "
                                   "their links start when they register")
        self.step_ns = int(1e9 / cfg["ephemeris"]["rate_hz"])   # as the ephemeris node steps
        self.history = GeometryHistory(HISTORY, max_span_ns=self.step_ns)
        # new topics wait for their consumer, as long as sim time waits for the nodes at start
        self.reader_wait_s = max(READER_WAIT_S, cfg["time"]["start_wait_s"])
        self.readers = ReaderWait(self.reader_wait_s)
        self.end_ns, self.done = None, False   # the run's end, once announced (finish_run)
        ns = self.get_namespace().rstrip("/")
        self._consumers = {k: f"{ns}/{v}" for k, v in CONSUMERS.items()}
        self.ledger = WindowLedger()  # sequence numbers, windows published per topic
        self.window_pubs = WindowPublishers(self, self.ledger, self.readers, self.stats)
        self.pubs = self.window_pubs.pubs   # topic -> publisher
        self._send = self.window_pubs.send
        self._started_unix_ns = time.time_ns()
        # batched data plane: every count link's windows of a step in one message
        self.counts_batches = (common.topic_batches("counts", cfg["shard"])
                               if le["data_plane"] == BATCHED else None)
        self._counts_out = CountsOut(self.phys.coincidence_window_s, self.schedule,
                                     self.ledger, self._send, self.stats, self.counts_batches)
        self.rows = BracketRows()       # the count single downlinks of a bracket, as rows
        self.last_k = None           # last window index processed
        self.visible_links = 0
        self._geometry_heard = time.monotonic()     # the last geometry (or the start), wall s

        # keep-all on the reader side: a busy step must not make the reader drop samples
        # both from the ephemeris only (common.sources)
        self.sources = Sources(self, cfg["sources"])
        self.geometry_topic = topic_link_geometry(cfg["shard"])
        # raw: deserialised in the callback, so that bytes rclpy cannot read are refused
        self.geometry = GeometryReader()
        self.sources.subscribe(LinkGeometryArray, self.geometry_topic, "ephemeris",
                               self._on_geometry, common.STREAM, self.stats.refuse, "geometry",
                               raw=True)
        self.sources.subscribe(GroundStationArray, common.TOPIC_GROUND_STATIONS, "ephemeris",
                               self._on_stations, common.LATCHED, self.stats.refuse, "stations")
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.tally_pub = self.create_publisher(WindowTally, common.TOPIC_WINDOW_TALLY,
                                               common.TALLY)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._step, clock=wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.get_logger().info(
            f"shard {cfg['shard']}, share "
            f"{sorted(self.share) if self.share is not None else 'all satellites'}, "
            f"scenario {le['scenario']}, "
            f"t_acq {self.schedule.t_acq_s:g} s, n_runs {self.schedule.n_runs}, "
            f"test period {le['test_period_s']:g} s")

    @property
    def plan(self) -> dict:
        return self.planner.plan

    # ------------------------------------------------------------------ inputs
    @shutdown_safe
    def _on_stations(self, msg) -> None:
        self.planner.set_stations(stations_from_msg(msg, self.stats.refuse, self.configured))
        self._replan()

    @shutdown_safe
    def _on_geometry(self, data: bytes) -> None:
        self._geometry_heard = time.monotonic()
        read = self.geometry.read(data, self.stats.refuse, self.satellites)
        if read is None:
            return
        cols, samples = read
        stamp = samples.stamp_ns
        why = future_problem(stamp, self._sim_now_ns(), "geometry stamp")
        if why:
            self.stats.refuse("geometry", why)
            return
        for lid in unusable_links(cols.values, cols.eta_total, cols.link_ids, samples):
            self.stats.refuse("geometry", f"link {lid}: non-finite value or eta_total outside 0..1")
            samples[lid] = samples[lid]._replace(visible=False, eta_total=0.0)
        last = self.history.latest_ns
        if not self.history.add(stamp, samples):
            self.stats.refuse("geometry", f"stamp {stamp} ns is not after the last {last} ns")
            return
        if last is not None and stamp - last > self.step_ns:
            self.stats.add("geometry_gaps")
            self.get_logger().warning(
                f"geometry gap: {(stamp - last) / 1e9:g} s between samples (step "
                f"{self.step_ns / 1e9:g} s); windows in it are not emulated")
        self.stats.add("geometry_samples")
        sats = samples.satellite_ids
        if sats != self.planner.satellites:
            self.planner.set_satellites(sats)
            self._replan()
        if self.last_k is None:
            # first window that starts at or after the first sample
            first = -(-(stamp - self.schedule.epoch_ns) // self.schedule.t_acq_ns)
            self.last_k = max(first, 0) - 1

    def _replan(self) -> None:
        new, refused = self.planner.update()
        for lid, why in refused:
            self.stats.refuse("link", f"{lid}: {why}")
        wanted, downstream = planned_topics(self.plan, self.batch_windows > 1,
                                            self.counts_batches)
        self.window_pubs.plan(wanted)      # a link that went away releases its publishers
        for topic in downstream:     # coincidence's tables of a click link, bell_test reads
            self.readers.add_downstream(topic)
        self.ledger.forget_links(self.plan)   # and its sequence numbers
        self._counts_out.forget_links(self.plan)
        if new:
            self.get_logger().info(f"{len(self.plan)} links planned, new: {', '.join(new[:20])}"
                                   + (" ..." if len(new) > 20 else ""))

    def _waiting_for_readers(self) -> bool:
        """True while a newly planned link's topic lacks its consumer (at most
        ``time.start_wait_s`` wall seconds, the start gate's limit, and at least
        READER_WAIT_S: :class:`core.graph.emulation.ReaderWait`): the node that makes the
        link's tests, bell_test for counts, coincidence for clicks (:data:`CONSUMERS`, in this
        node's namespace); another reader (a recorder, a user's tool) does not end the wait.
        A click link also waits, once, for bell_test to read coincidence's tables of it."""
        def downstream_reads(topic):
            infos = self.get_subscriptions_info_by_topic(topic)
            names = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos}
            return any(is_shard_of(n, self._consumers["counts"]) for n in names)

        def warn(kind, topic):
            who, then = ((self._consumers["counts"], "the link's first tests may be lost")
                         if kind == "downstream" else
                         (self._consumer_of(topic), "its windows go to the readers there are"))
            self.get_logger().warning(f"{self.resolve_topic_name(topic)}: no {who} read it "
                                      f"after {self.reader_wait_s:g} s; {then}")
        return self.readers.waiting(
            downstream_reads, lambda topic: topic in self.pubs,
            lambda topic: consumer_reads(self, self.pubs[topic], self._consumer_of(topic)),
            warn)

    def _consumer_of(self, topic: str) -> str:
        return self._consumers["counts" if topic.endswith("/counts") else "clicks"]

    # ------------------------------------------------------------------ windows
    def _sim_now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def finish_run(self, end_ns: int) -> None:
        """The run ends at sim ``end_ns``: emulate every window due up to it, then be done."""
        self.end_ns = int(end_ns)

    def finish_left(self) -> tuple:
        return "windows", windows_left(self.schedule, self.last_k, self.history.latest_ns,
                                       self.end_ns, self.step_ns)

    @shutdown_safe
    def _step(self) -> None:
        until = finish_until(self.history.latest_ns, self.end_ns, self.step_ns,
                             self._sim_now_ns())
        if self.end_ns is not None and until is not None and (self.last_k is None or not (
                self.plan and self.schedule.due(self.last_k, until, 1))):
            self.done = True        # every window due up to the end emulated
        if until is None or self.last_k is None or not self.plan or self.done:
            return
        if self._waiting_for_readers():
            return
        due = self.schedule.due(self.last_k, until, self.max_windows)
        deadline = time.monotonic() + STEP_BUDGET_S
        for i in range(0, len(due), self.chunk_windows):
            if time.monotonic() > deadline:     # yield: geometry and stations keep flowing
                return
            if not rclpy.ok():          # shutting down (Ctrl-C) between two windows
                return
            chunk = due[i:i + self.chunk_windows]
            try:
                self._emulate(chunk)
            except Exception:
                if not rclpy.ok():
                    return
                raise
            self.last_k = chunk[-1]

    def _emulate(self, ks: list) -> None:
        """Windows ``ks`` in order: count single downlinks as rows (core.graph.count_plane),
        other count links per link (count_windows), click links window by window or batched."""
        counts = {}                     # link id -> ([window index], [WindowLink])
        drawn = {}                      # id(CountRows) -> (rows, [k], [their RowWindows])
        for k in ks:
            t0 = self.schedule.start_ns(k)
            br, visible_ids = self.history.visible_links(t0, self.plan, self.planner.version)
            if br is None:              # before the first sample, or across a geometry gap
                self.stats.add("windows_without_geometry")
                continue
            bgs = None if self.sun is None else self.sun.at(t0, self.planner.stations)
            _, rest = self.rows.split(self.history, self.plan, visible_ids, br)
            visible = self.rows.draw(drawn, self.seed, k, t0, br, self.planner.stations,
                                     self.hw, self.phys, bgs)
            for lid in rest:
                spec, settings = self.plan[lid]
                samples = self.history.link_samples(spec, t0)
                wl = window_budget(spec, samples, self.planner.stations, self.hw,
                                   self.sat_background_rate_hz, self.le["swap_probability"],
                                   bgs)
                if wl is None:
                    continue
                visible += 1
                if spec.mode == MODE_COUNT:
                    kk, wls = counts.setdefault(lid, ([], []))
                    kk.append(k)
                    wls.append(wl)
                else:
                    self._emulate_clicks(k, spec, settings, wl)
            self.visible_links = visible
            self.stats.add("windows_emulated")
            self.stats.add("link_windows_emulated", visible)
        for key, held in self.batches.drain():
            send_click_batch(self._send, self.stats, key, held)
        for rows, kk, windows in drawn.values():     # the rows' windows, link by link
            self._counts_out.add_rows(rows, kk, windows)
        for lid, (kk, wls) in counts.items():
            spec, settings = self.plan[lid]
            self._counts_out.add(spec, settings, zip(
                kk, count_windows(self.seed, lid, kk, wls, settings, self.phys)))
        self._counts_out.flush()

    def _emulate_clicks(self, k: int, spec, settings, wl) -> None:
        lid = spec.link_id
        t0, t1 = self.schedule.start_ns(k), self.schedule.end_ns(k)
        win = click_window(self.seed, lid, k, wl, settings, self.phys)
        ends = {"a": (win.a, settings.angles_a_deg, wl.light_time_a_s, wl.light_time_rate_a),
                "b": (win.b, settings.angles_b_deg, wl.light_time_b_s, wl.light_time_rate_b)}
        for end in hardware_ends(spec):
            # the clicks drawn for a station's end, for a stand-in telescope: only while read
            topic = common.topic_emulated_clicks(lid, end)
            pub = self.pubs.get(topic)
            if pub is not None and pub.get_subscription_count() > 0:
                clicks, angles, lt, lr = ends[end]
                self._send(topic, clicks_msg(
                    lid, end, spec.end_ids[0 if end == "a" else 1], t0, t1, k,
                    self.ledger.next_seq(lid, "emulated_" + end), lt, lr, angles, clicks.times_ps,
                    clicks.setting, clicks.outcome), windows=0)
        for end in spec.emulated_ends:
            clicks, angles, lt, lr = ends[end]
            seq = self.ledger.next_seq(lid, end)
            frame = spec.end_ids[0 if end == "a" else 1]
            if self.batch_windows > 1:
                for held in self.batches.add((lid, end), (
                        k, t0, t1, seq, lt, lr, frame, angles,
                        (clicks.times_ps, clicks.setting, clicks.outcome))):
                    send_click_batch(self._send, self.stats, (lid, end), held)
                continue
            if self._send(common.topic_clicks(lid, end), clicks_msg(
                    lid, end, frame, t0, t1, k, seq, lt, lr, angles, clicks.times_ps,
                    clicks.setting, clicks.outcome)):
                self.stats.add("clicks_messages_published")
                self.stats.add("clicks_published", int(clicks.times_ps.size))

    # ------------------------------------------------------------------ tally, stop
    def _publish_tally(self, final: bool = False) -> None:
        """The windows published so far per window topic, on ``link_emulator/windows_published``
        (a recorder counts from it the windows it never heard)."""
        self.tally_pub.publish(tally_msg(self, self.ledger, self._started_unix_ns, final))

    def destroy_node(self):
        """At the stop: publish the final tally (the windows sent are known: it need not wait
        for them), wait (at most WINDOWS_ACK_S) until the readers have every window sent and
        (at most TALLY_ACK_S from its publication) until the tally's readers have it; log
        "published N windows on M topics"."""
        try:
            self._publish_tally(final=True)
            t0 = time.monotonic()
            unacked = 0
            for pub in list(self.pubs.values()):
                left = t0 + WINDOWS_ACK_S - time.monotonic()
                if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                    unacked += 1
            left = max(0.0, t0 + TALLY_ACK_S - time.monotonic())
            acked = self.tally_pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            self.get_logger().info(self.ledger.stop_line(acked, unacked, WINDOWS_ACK_S,
                                                         TALLY_ACK_S))
        except Exception as e:  # noqa: BLE001 - the context went away: the stop goes on
            self.get_logger().warning(f"final window tally: {type(e).__name__}: {e}")
        super().destroy_node()

    # ------------------------------------------------------------------ diagnostics
    @shutdown_safe
    def _publish_diagnostics(self) -> None:
        if self.ledger.tally:         # from the first window on (sim time runs then)
            self._publish_tally()
        now = self._sim_now_ns()
        lag = ((now - self.schedule.end_ns(self.last_k)) / 1e9 if self.last_k is not None
               else float("nan"))
        modes = [spec.mode for spec, _ in self.plan.values()]
        values = dict(self.stats.values(), links_planned=len(self.plan),
                      links_click_mode=modes.count(MODE_CLICK),
                      links_visible=self.visible_links, satellites=len(self.planner.satellites),
                      stations=len(self.planner.stations), last_window_index=self.last_k,
                      lag_behind_sim_time_s=f"{lag:.3f}", sim_time_s=f"{now / 1e9:.3f}",
                      geometry_age_s=f"{time.monotonic() - self._geometry_heard:.1f}")
        level = OK
        message = "ok"
        if self.stats.refused:
            level, message = WARN, f"inputs refused: {self.stats.last_refusal}"
        if self.stats.counts.get("windows_unsent"):
            level, message = WARN, "windows not sent (publish failed)"
        if self.last_k is not None and lag > 10 * max(1.0, self.le["test_period_s"]):
            level, message = WARN, f"falling behind sim time by {lag:.1f} s"
        stale, why = staleness(self.resolve_topic_name(self.geometry_topic),
                               time.monotonic() - self._geometry_heard)
        if stale > level:
            level, message = stale, why
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "link_emulator", level, message, values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run(LinkEmulatorNode, args, executor="events")


if __name__ == "__main__":
    raise SystemExit(main())
