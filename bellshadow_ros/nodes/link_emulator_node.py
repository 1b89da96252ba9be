"""link_emulator: emulates the photon pairs of every visible link of its share of satellites.

On sim time (use_sim_time; /clock from ephemeris). Window k of the schedule
(:class:`core.graph.schedule.WindowSchedule`) is emulated once sim time has passed its end and a
geometry sample at or after its start has arrived; its link state is interpolated between the two
geometry samples around its start, and its generator is derived from (seed, link id, k), so every
window is reproducible by the library alone.

Subscribes
  links/geometry              bellshadow_msgs/LinkGeometryArray (shard k/N of N > 1:
                               links/geometry/shard<k>of<N>, only the links it owns)
  ground_stations             bellshadow_msgs/GroundStationArray (transient local)
Publishes
  links/<id>/counts           bellshadow_msgs/CoincidenceCounts, count-mode links, per window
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
                               published per window topic so far, once a wall second and,
                               final, at the stop (held until its readers have it, at most
                               TALLY_ACK_S); the stop also logs "published N windows on M
                               topics"
  /diagnostics                 diagnostic_msgs/DiagnosticArray, once a wall second

Names are relative to the node's namespace (``bellshadow launch --namespace``).
Parameters: every key of the link_emulator, bell, hardware, ephemeris and sources sections
and ``seed`` (``link_emulator.satellite_ids``: this emulator's share), read-only.
"""


from __future__ import annotations

import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from bellshadow_msgs.msg import (
    CoincidenceCounts,
    DetectorClicks,
    DetectorClicksBatch,
    GroundStationArray,
    LinkGeometryArray,
    WindowTally,
)

from ..core.config import ConfigError
from ..core.config.crossref import waiting_stations
from ..core.graph.inputs import future_problem
from ..core.graph.link_state import GeometryHistory, SunBackgrounds, window_budget
from ..core.graph.plan import MODE_CLICK, MODE_COUNT, LinkPlanner, parse_pairs, share_of
from ..core.graph.window import PhysicsParams, click_window, count_windows
from ..core.physics.channel import hardware_from_config
from ..core.shard import is_shard_of
from . import common
from .common.convert import (
    configured_inputs,
    samples_from_columns,
    stations_from_msg,
    time_msg,
)
from .common.diagnostics import (
    OK,
    WARN,
    LogLimiter,
    Stats,
    diagnostic_status,
    publish_diagnostics,
    staleness,
)
from .common.geometry_cdr import F64_FIELDS, GeometryDecoder
from .common.held import consumer_reads
from .common.names import topic_link_geometry
from .common.params import load_link_config
from .common.run import run, shutdown_safe
from .common.sources import Sources
from .common.windows import clicks_batch_msg, clicks_msg, counts_array, counts_msg

HISTORY = 600  # geometry samples kept (the emulator may lag this many samples behind)
STEP_BUDGET_S = 0.05  # wall time one processing step may take before it yields
CHUNK_WINDOWS = 30   # windows emulated together (a count-mode link's draws at once)
READER_WAIT_S = 2.0  # wall time a newly planned link waits for its first reader
WINDOWS_ACK_S = 4.0  # wall time the stop waits (at most) for the readers of the windows sent
TALLY_ACK_S = 8.0    # and then for the readers of the final tally (a loaded reader acks late;
                     # the launcher's stop gives the emulator EMULATOR_FINISH_S for both)
#: The geometry a window uses, checked finite: LinkSample's numbers.
SAMPLE_COLUMNS = [F64_FIELDS.index(f) for f in ("range_m", "range_rate_mps", "elevation_rad",
                                                "light_time_s", "eta_total")]
#: The node that consumes a link's windows (the launcher's names), by topic kind.
CONSUMERS = {"counts": "bell_test", "clicks": "coincidence"}


class LinkEmulatorNode(Node):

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
        self._click_batches = {}     # (link id, end) -> windows waiting for their batch

        self.stats = Stats(self.get_logger())
        self.share = share_of(cfg, le["satellite_ids"] or None)   # with the config's shard
        self.planner = LinkPlanner(le, cfg["bell"]["key_settings"], share=self.share)
        self.satellites, self.configured = configured_inputs(cfg)
        waiting = waiting_stations(cfg)
        if waiting:
            self.get_logger().info(f"config names stations not configured here: {waiting}; "
                                   "their links start when they register")
        self.step_ns = int(1e9 / cfg["ephemeris"]["rate_hz"])   # as the ephemeris node steps
        self.history = GeometryHistory(HISTORY, max_span_ns=self.step_ns)
        self.pubs = {}               # topic -> publisher
        self._new_topics = {}        # topic -> wall time it was created, until it has a reader
        # click links: the tables coincidence makes of them, until bell_test reads them
        # (topic -> wall time first planned; None once waited for)
        self._downstream = {}
        ns = self.get_namespace().rstrip("/")
        self._consumers = {k: f"{ns}/{v}" for k, v in CONSUMERS.items()}
        self._unsent = LogLimiter()
        self.seq = {}                # (link id, end or "counts") -> next sequence number
        self.tally = {}              # window topic (fully qualified) -> windows published
        self._started_unix_ns = time.time_ns()
        self._counts_msgs = {}       # link id -> (spec, settings, its last CoincidenceCounts)
        self.last_k = None           # last window index processed
        self.visible_links = 0
        self._geometry_heard = time.monotonic()     # the last geometry (or the start), wall s

        # keep-all on the reader side: a busy step must not make the reader drop samples
        # both from the ephemeris only (common.sources)
        self.sources = Sources(self, cfg["sources"])
        self.geometry_topic = topic_link_geometry(cfg["shard"])
        # raw: the bytes are read with numpy (geometry_cdr), not one Python object per link
        self.geometry = GeometryDecoder()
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
        try:
            cols = self.geometry.decode(data)
        except ValueError as e:
            self.stats.refuse("geometry", f"not a LinkGeometryArray: {e}")
            return
        stamp, samples = samples_from_columns(cols, self.stats.refuse, self.satellites)
        why = future_problem(stamp, self._sim_now_ns(), "geometry stamp")
        if why:
            self.stats.refuse("geometry", why)
            return
        v = cols.values[:, SAMPLE_COLUMNS]
        eta = cols.column("eta_total")
        unusable = ~(np.isfinite(v).all(axis=1) & (eta >= 0.0) & (eta <= 1.0))
        bad = [lid for lid in (cols.link_ids[i] for i in np.flatnonzero(unusable))
               if lid in samples] if unusable.any() else []
        for lid in bad:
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
        sats = sorted({lid.split("__")[0] for lid in samples})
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
        for spec, _ in self.plan.values():
            if spec.mode == MODE_COUNT:
                self._publisher(CoincidenceCounts, common.topic_counts(spec.link_id))
            else:
                for end in spec.emulated_ends:
                    self._publisher(*self._clicks_topic(spec.link_id, end))
                for end in self._hardware_ends(spec):
                    self._publisher(DetectorClicks,
                                    common.topic_emulated_clicks(spec.link_id, end), wait=False)
                # and the coincidence node's tables of the link, which bell_test reads
                down = (common.topic_counts_batch(spec.link_id) if self.batch_windows > 1
                        else common.topic_counts(spec.link_id))
                self._downstream.setdefault(down, time.monotonic())
        # links that went away (a station left) release their publishers and sequence numbers
        wanted = {common.topic_counts(spec.link_id) if spec.mode == MODE_COUNT else
                  self._clicks_topic(spec.link_id, end)[1]
                  for spec, _ in self.plan.values()
                  for end in (spec.emulated_ends if spec.mode != MODE_COUNT else ("",))}
        wanted |= {common.topic_emulated_clicks(spec.link_id, end)
                   for spec, _ in self.plan.values() for end in self._hardware_ends(spec)}
        for topic in set(self.pubs) - wanted:
            self.destroy_publisher(self.pubs.pop(topic))
        for key in [key for key in self.seq if key[0] not in self.plan]:
            del self.seq[key]
        for lid in [lid for lid in self._counts_msgs if lid not in self.plan]:
            del self._counts_msgs[lid]
        if new:
            self.get_logger().info(f"{len(self.plan)} links planned, new: {', '.join(new[:20])}"
                                   + (" ..." if len(new) > 20 else ""))

    def _clicks_topic(self, lid: str, end: str):
        """``(message type, topic)`` of an emulated end's clicks: per window, or batches."""
        if self.batch_windows > 1:
            return DetectorClicksBatch, common.topic_clicks_batch(lid, end)
        return DetectorClicks, common.topic_clicks(lid, end)

    def _publisher(self, msg_type, topic, wait=True):
        """The publisher of ``topic``; a new one's first windows wait for its consumer
        (``wait``: :meth:`_waiting_for_readers`)."""
        if topic not in self.pubs:
            self.pubs[topic] = self.create_publisher(msg_type, topic, common.STREAM)
            if wait:
                self._new_topics[topic] = time.monotonic()
        return self.pubs[topic]

    @staticmethod
    def _hardware_ends(spec) -> tuple:
        """The ends of a click-mode link that a hardware-in-the-loop station publishes."""
        if spec.mode == MODE_COUNT:
            return ()
        return tuple(e for e in ("a", "b") if e not in spec.emulated_ends)

    def _waiting_for_readers(self) -> bool:
        """True while a newly planned link's topic lacks its consumer (at most READER_WAIT_S
        wall seconds): its first windows would go to nobody (the topics are volatile), so the
        emulation waits and then catches up instead. The consumer is the node that makes the
        link's tests: bell_test for counts, coincidence for clicks (:data:`CONSUMERS`, in this
        node's namespace); another reader (a recorder, a user's tool) alone does not end the
        wait. A click link also waits, once, for bell_test to read the tables coincidence
        makes of it (their publisher does not wait: its first tables would be lost)."""
        now = time.monotonic()
        for topic, since in list(self._downstream.items()):
            if since is None:
                continue
            infos = self.get_subscriptions_info_by_topic(topic)
            names = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos}
            reads = any(is_shard_of(n, self._consumers["counts"]) for n in names)
            if not reads and now - since <= READER_WAIT_S:
                continue
            if not reads:
                self.get_logger().warning(
                    f"{self.resolve_topic_name(topic)}: no {self._consumers['counts']} read it "
                    f"after {READER_WAIT_S:g} s; the link's first tests may be lost")
            self._downstream[topic] = None           # waited once: never again
        if any(v is not None for v in self._downstream.values()):
            return True
        for topic, since in list(self._new_topics.items()):
            pub = self.pubs.get(topic)
            if pub is not None and now - since <= READER_WAIT_S \
                    and not self._consumer_reads(topic, pub):
                continue
            if pub is not None and now - since > READER_WAIT_S:
                self.get_logger().warning(
                    f"{self.resolve_topic_name(topic)}: no {self._consumer_of(topic)} read it "
                    f"after {READER_WAIT_S:g} s; its windows go to the readers there are")
            del self._new_topics[topic]
        return bool(self._new_topics)

    def _consumer_of(self, topic: str) -> str:
        return self._consumers["counts" if topic.endswith("/counts") else "clicks"]

    def _consumer_reads(self, topic: str, pub) -> bool:
        """The consumer subscribes to ``topic`` and the publisher has matched every reader
        the graph shows (discovery and matching are not one event)."""
        return consumer_reads(self, pub, self._consumer_of(topic))

    # ------------------------------------------------------------------ windows
    def _sim_now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    @shutdown_safe
    def _step(self) -> None:
        if self.last_k is None or self.history.latest_ns is None or not self.plan:
            return
        if self._waiting_for_readers():
            return
        until = min(self._sim_now_ns(), self.history.latest_ns)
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
        """Windows ``ks``, in order: click-mode links window by window (or in batches of
        consecutive windows, all sent by the end of the call), the count-mode windows of each
        link drawn together (count_windows) and then published in order."""
        counts = {}                     # link id -> ([window index], [WindowLink])
        for k in ks:
            t0 = self.schedule.start_ns(k)
            br, visible_ids = self.history.visible_links(t0, self.plan, self.planner.version)
            if br is None:              # before the first sample, or across a geometry gap
                self.stats.add("windows_without_geometry")
                continue
            visible = 0
            bgs = None if self.sun is None else self.sun.at(t0, self.planner.stations)
            for lid in visible_ids:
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
        for key in list(self._click_batches):
            self._send_click_batch(key)
        for lid, (kk, wls) in counts.items():
            spec, settings = self.plan[lid]
            for k, cw in zip(kk, count_windows(self.seed, lid, kk, wls, settings, self.phys)):
                seq = self._next_seq(lid, "counts")
                if self._send(common.topic_counts(lid), self._counts_msg(
                        spec, settings, self.schedule.start_ns(k), self.schedule.end_ns(k), k,
                        seq, cw)):
                    self.stats.add("counts_published")

    def _emulate_clicks(self, k: int, spec, settings, wl) -> None:
        lid = spec.link_id
        t0, t1 = self.schedule.start_ns(k), self.schedule.end_ns(k)
        win = click_window(self.seed, lid, k, wl, settings, self.phys)
        ends = {"a": (win.a, settings.angles_a_deg, wl.light_time_a_s, wl.light_time_rate_a),
                "b": (win.b, settings.angles_b_deg, wl.light_time_b_s, wl.light_time_rate_b)}
        for end in self._hardware_ends(spec):
            # the clicks drawn for a station's end, for a stand-in telescope: only while read
            topic = common.topic_emulated_clicks(lid, end)
            pub = self.pubs.get(topic)
            if pub is not None and pub.get_subscription_count() > 0:
                clicks, angles, lt, lr = ends[end]
                self._send(topic, clicks_msg(
                    lid, end, spec.end_ids[0 if end == "a" else 1], t0, t1, k,
                    self._next_seq(lid, "emulated_" + end), lt, lr, angles, clicks.times_ps,
                    clicks.setting, clicks.outcome), windows=0)
        for end in spec.emulated_ends:
            clicks, angles, lt, lr = ends[end]
            seq = self._next_seq(lid, end)
            frame = spec.end_ids[0 if end == "a" else 1]
            if self.batch_windows > 1:
                key = (lid, end)
                held = self._click_batches.get(key)
                if held and held[-1][0] != k - 1:   # not consecutive: the held batch goes
                    self._send_click_batch(key)
                held = self._click_batches.setdefault(key, [])
                held.append((k, t0, t1, seq, lt, lr, frame, angles,
                             (clicks.times_ps, clicks.setting, clicks.outcome)))
                if len(held) >= self.batch_windows:
                    self._send_click_batch(key)
                continue
            if self._send(common.topic_clicks(lid, end), clicks_msg(
                    lid, end, frame, t0, t1, k, seq, lt, lr, angles, clicks.times_ps,
                    clicks.setting, clicks.outcome)):
                self.stats.add("clicks_messages_published")
                self.stats.add("clicks_published", int(clicks.times_ps.size))

    def _send_click_batch(self, key) -> None:
        """Publish the windows held for ``key`` = (link id, end) as one DetectorClicksBatch."""
        held = self._click_batches.pop(key, None)
        if not held:
            return
        lid, end = key
        cols = list(zip(*held))
        msg = clicks_batch_msg(lid, end, held[0][6], cols[1], cols[2], cols[0], cols[3],
                               cols[4], cols[5], held[0][7], cols[8])
        if self._send(common.topic_clicks_batch(lid, end), msg, first_k=held[0][0],
                      windows=len(held)):
            self.stats.add("clicks_messages_published")
            self.stats.add("clicks_published", len(msg.time_tags_ps))

    def _counts_msg(self, spec, settings, t0, t1, k, seq, cw):
        """The CoincidenceCounts message of a count window: the link's last one with the
        window's fields set (a publish copies it; building a new one field by field costs
        about as much as publishing it)."""
        lid = spec.link_id
        last = self._counts_msgs.get(lid)
        if last is None or last[0] is not spec or last[1] is not settings:
            msg = counts_msg(lid, spec.scenario, "count", t0, t1, k, seq, settings, cw.table,
                             cw.singles_a, cw.singles_b, cw.accidentals_expected,
                             self.phys.coincidence_window_s)
            self._counts_msgs[lid] = spec, settings, msg
            return msg
        msg = last[2]
        msg.header.stamp = time_msg(t1)
        msg.window_start_ns, msg.window_end_ns = int(t0), int(t1)
        msg.window_index, msg.sequence = int(k), int(seq)
        msg.counts = counts_array(cw.table)
        msg.singles_a, msg.singles_b = int(cw.singles_a), int(cw.singles_b)
        msg.accidentals_expected = float(cw.accidentals_expected)
        return msg

    def _send(self, topic: str, msg, first_k=None, windows: int = 1) -> bool:
        """Publish one window (or a batch of ``windows`` windows from ``first_k`` on; counted
        in the tally, :meth:`_publish_tally`; 0: not a window topic). A publish that fails
        (a reader killed without leaving keeps a reliable keep-all history full until DDS
        drops it) counts the window as unsent and the emulation goes on: its sequence numbers
        are spent, so readers count the gap as lost."""
        try:
            self.pubs[topic].publish(msg)
            if windows:
                fq = self.resolve_topic_name(topic)
                self.tally[fq] = self.tally.get(fq, 0) + windows
            return True
        except _rclpy.RCLError as e:
            if not rclpy.ok():
                raise
            self.stats.add("windows_unsent")
            what = (f"window {msg.window_index}" if first_k is None else
                    f"batch of windows from {first_k}")
            line = self._unsent((topic,), f"{self.resolve_topic_name(topic)}: {what} "
                                          f"not sent ({e}); "
                                          "counted as unsent, its reader sees a gap")
            if line is not None:
                self.get_logger().warning(line)
            return False

    def _next_seq(self, lid, end) -> int:
        s = self.seq.get((lid, end), 0)
        self.seq[(lid, end)] = s + 1
        return s

    # ------------------------------------------------------------------ tally, stop
    def _publish_tally(self, final: bool = False) -> None:
        """The windows published so far per window topic, on ``link_emulator/windows_published``
        (a recorder counts from it the windows it never heard)."""
        topics = sorted(self.tally)
        msg = WindowTally(node=self.get_fully_qualified_name(),
                          started_unix_ns=self._started_unix_ns, final=final, topics=topics,
                          windows_published=[self.tally[t] for t in topics])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.tally_pub.publish(msg)

    def destroy_node(self):
        """At the stop: wait (at most WINDOWS_ACK_S) until the readers have every window sent,
        publish the final tally and wait (at most TALLY_ACK_S) until its readers have it, log
        "published N windows on M topics"."""
        try:
            deadline = time.monotonic() + WINDOWS_ACK_S
            unacked = 0
            for pub in list(self.pubs.values()):
                left = deadline - time.monotonic()
                if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                    unacked += 1
            self._publish_tally(final=True)
            acked = self.tally_pub.wait_for_all_acked(Duration(seconds=TALLY_ACK_S))
            self.get_logger().info(
                f"published {sum(self.tally.values())} windows on {len(self.tally)} topics"
                + ("" if acked else f"; the final tally was not acknowledged by every reader "
                                    f"within {TALLY_ACK_S:g} s")
                + (f"; {unacked} window topics not acknowledged by every reader within "
                   f"{WINDOWS_ACK_S:g} s" if unacked else ""))
        except Exception as e:  # noqa: BLE001 - the context went away: the stop goes on
            self.get_logger().warning(f"final window tally: {type(e).__name__}: {e}")
        super().destroy_node()

    # ------------------------------------------------------------------ diagnostics
    @shutdown_safe
    def _publish_diagnostics(self) -> None:
        if self.tally:                # from the first window on (sim time runs then)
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
