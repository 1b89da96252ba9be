"""coincidence: pairs the two click streams of each click-mode link into coincidence tables.

Clicks come from the link emulator or from real hardware (a station marked
hardware_in_the_loop publishes its own end). Both ends of window k are paired by
:class:`core.graph.pairing.ClickPairing` and coincide with
:func:`core.graph.window.coincide_window` (multi-click outcomes from the (seed, link, k) generator),
so every table is reproducible by the library. A table's sequence number is end a's.
With ``link_emulator.click_batch_windows`` N > 1 the emulated ends arrive as batches of
consecutive windows and the tables go out in batches (the windows paired by one input message);
each window is checked, paired and coincided exactly as a per-window message would be.

Subscribes
  constellation/ephemeris,          to know the click-mode links (the shard's satellites)
  ground_stations
  links/<id>/clicks/a, .../b         bellshadow_msgs/DetectorClicks, from the link emulator
                                      (a hardware station's end: from its source_node only)
  links/<id>/clicks_batch/a, .../b   bellshadow_msgs/DetectorClicksBatch (N > 1), the link
                                      emulator's ends; hardware ends stay per window
  stations/<id>/clicks               bellshadow_msgs/DetectorClicks of a hardware station's
                                      ends of all its links (each naming its link and end),
                                      from its source_node only; taken as on the link's
                                      clicks/<end>
  link_emulator/windows_published    the emulators' window tallies: at the run's end
                                      (run_end) every window they sent is paired before this
                                      node exits (core/graph/finish.py)
Publishes
  links/<id>/counts                  bellshadow_msgs/CoincidenceCounts, one per paired window
  links/<id>/counts_batch            bellshadow_msgs/CoincidenceCountsBatch instead (N > 1)
  coincidence/windows_published      bellshadow_msgs/WindowTally, the tables published per
                                      topic, once a wall second and, final, at the stop
  /diagnostics                        once a wall second: rates, refused inputs, lost and
                                      unpaired windows, lag behind sim time

Names are relative to the node's namespace (``bellshadow launch --namespace``).
Parameters: every key of the bell and sources sections and ``seed``, read-only.
"""


from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from bellshadow_msgs.msg import (
    CoincidenceCounts,
    CoincidenceCountsBatch,
    DetectorClicks,
    DetectorClicksBatch,
)

from ..core.graph.inputs import future_problem
from ..core.graph.pairing import ClickPairing
from ..core.graph.plan import MODE_CLICK
from ..core.graph.window import coincide_window, expected_accidentals
from . import common
from .common.diagnostics import (
    OK,
    WARN,
    Stats,
    clip,
    diagnostic_status,
    publish_diagnostics,
    staleness,
)
from .common.held import HeldPublisher
from .common.params import load_link_config
from .common.planner import PlanFollower
from .common.run import run, shutdown_safe
from .common.tallies import TallyReader, TallyWriter
from .common.windows import (
    check_clicks,
    check_clicks_batch,
    clicks_arrays,
    clicks_batch_windows,
    counts_batch_msg,
    counts_msg,
)

MAX_PENDING = 2048   # windows waiting for their other end, per link
READER_WAIT_S = 2.0  # wall seconds a new link's tables wait for bell_test to read them, at
                     # least (time.start_wait_s, the start gate's limit, if longer)
TABLES_ACK_S = 4.0   # wall seconds the stop waits for the tables' and then for the final
TALLY_ACK_S = 4.0    # tally's acknowledgements


def _angles_problem(settings, end: str, angles_deg) -> str | None:
    """Why an end's clicks carry other analyser angles than the link's (None: they do not)."""
    want = settings.angles_a_deg if end == "a" else settings.angles_b_deg
    if tuple(angles_deg) != tuple(want):
        return f"setting_angles_deg {tuple(angles_deg)} differ from the link's {want}"
    return None


class CoincidenceNode(Node):
    stop_work_s = TABLES_ACK_S + TALLY_ACK_S    # destroy_node's waits (run.TeardownWatchdog)

    def __init__(self):
        super().__init__("coincidence")
        cfg, self.schedule = load_link_config(self, "coincidence")
        self.seed = cfg["seed"]
        self.coincidence_window_s = cfg["bell"]["coincidence_window_s"]
        self.max_clicks = cfg["bell"]["max_clicks_per_window"]
        self.batch_windows = cfg["link_emulator"]["click_batch_windows"]
        self._rows = {}              # link id -> paired windows not yet sent (batches)
        self.stats = Stats(self.get_logger())
        self.links = {}              # link id -> (LinkSpec, Settings, ClickPairing)
        self.pubs = {}               # link id -> HeldPublisher of its tables
        self.station_links = {}      # hardware station id -> its click links' ids
        ns = self.get_namespace().rstrip('/')
        self._bell_test, self._emulator = f"{ns}/bell_test", f"{ns}/link_emulator"
        self.reader_wait_s = max(READER_WAIT_S, cfg["time"]["start_wait_s"])
        self.tallies = TallyReader(self)       # the emulators' windows, for the run's end
        self.tally_out = TallyWriter(self, time.time_ns())
        self.end_ns, self.done = None, False
        self.last_end_ns = None
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.planner = PlanFollower(self, cfg, self.stats, self._add_link, self._drop_link)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.create_timer(0.05, self._release_held, clock=wall)
        self.get_logger().info(f"coincidence window {self.coincidence_window_s:g} s, t_acq "
                               f"{self.schedule.t_acq_s:g} s")

    def _add_link(self, spec, settings):
        if spec.mode != MODE_CLICK:
            return
        lid = spec.link_id
        self.links[lid] = (spec, settings, ClickPairing(MAX_PENDING))
        batched = self.batch_windows > 1
        pub = (self.create_publisher(CoincidenceCountsBatch, common.topic_counts_batch(lid),
                                     common.STREAM) if batched else
               self.create_publisher(CoincidenceCounts, common.topic_counts(lid), common.STREAM))
        # its first tables wait (at most READER_WAIT_S) until bell_test reads them
        self.pubs[lid] = HeldPublisher(self, pub, self._bell_test, self.reader_wait_s)
        for i, end in enumerate(("a", "b")):
            if batched and end not in spec.hardware_ends:
                self.tallies.read(common.topic_clicks_batch(lid, end))
                self.planner.sources.subscribe(
                    DetectorClicksBatch, common.topic_clicks_batch(lid, end), "link_emulator",
                    lambda m, lid=lid, end=end: self._on_clicks_batch(lid, end, m),
                    common.STREAM, self.stats.refuse, "clicks")
                continue
            topic = common.topic_clicks(lid, end)
            self.tallies.read(topic)
            source = "link_emulator"
            if end in spec.hardware_ends:
                sid = spec.end_ids[i]
                source = lambda sid=sid: self._source_node(sid)  # noqa: E731
                self._watch_station(sid, lid, source)
            self.planner.sources.subscribe(
                DetectorClicks, topic, source,
                lambda m, lid=lid, end=end: self._on_clicks(lid, end, m), common.STREAM,
                self.stats.refuse, "clicks")

    def _watch_station(self, sid, lid, source):
        """Take hardware station ``sid``'s clicks of ``lid`` on stations/<sid>/clicks too."""
        if sid not in self.station_links:
            self.station_links[sid] = set()
            self.planner.sources.subscribe(
                DetectorClicks, common.topic_station_clicks(sid), source,
                lambda m, sid=sid: self._on_station_clicks(sid, m), common.STREAM,
                self.stats.refuse, "clicks")
        self.station_links[sid].add(lid)

    @shutdown_safe
    def _on_station_clicks(self, sid, m):
        """Clicks on stations/<sid>/clicks: those of a hardware end of ``sid``'s click links,
        taken as on the link's clicks/<end>; the rest refused."""
        link = self.links.get(m.link_id) if m.link_id in self.station_links.get(sid, ()) else None
        spec = link[0] if link is not None else None
        if spec is None or m.end not in spec.hardware_ends or \
                spec.end_ids["ab".index(m.end)] != sid:
            self.stats.refuse("clicks", f"station {sid}: link {clip(m.link_id, 64)!r} end "
                                        f"{clip(m.end, 8)!r} is not a hardware end of the "
                                        "station's click links")
            return
        self._on_clicks(m.link_id, m.end, m)

    def _drop_link(self, lid):
        if self.links.pop(lid, None) is None:
            return                              # a count-mode link: nothing held here
        for sid in [s for s, links in self.station_links.items() if lid in links]:
            self.station_links[sid].discard(lid)
            if not self.station_links[sid]:
                del self.station_links[sid]
                self.planner.sources.unsubscribe(common.topic_station_clicks(sid))
        for end in ("a", "b"):
            self.planner.sources.unsubscribe(common.topic_clicks(lid, end))
            self.planner.sources.unsubscribe(common.topic_clicks_batch(lid, end))
        self._rows.pop(lid, None)
        self.destroy_publisher(self.pubs.pop(lid).pub)

    def _source_node(self, sid: str) -> str:
        """The node whose clicks are hardware station ``sid``'s (its ``source_node``)."""
        st = self.planner.planner.stations.get(sid)
        return st.source_node if st is not None else f"(station {sid!r} is not registered)"

    @shutdown_safe
    def _on_clicks(self, lid, end, m):
        self.tallies.received(common.topic_clicks(lid, end))
        spec, settings, pairing = self.links[lid]
        n_set = settings.n_a if end == "a" else settings.n_b
        why = check_clicks(m, lid, end, n_set, self.schedule.t_acq_ns, self.schedule.epoch_ns,
                           self.max_clicks)
        if not why:
            why = future_problem(m.window_end_ns, self.get_clock().now().nanoseconds,
                                 "window_end_ns")
        why = why or _angles_problem(settings, end, m.setting_angles_deg)
        if why:
            self.stats.refuse("clicks", f"{lid}/{end}: {why}")
            return
        self.stats.add("click_messages_received")
        self._deliver(lid, end, m, clicks_arrays(m))
        self._send_rows(lid)

    @shutdown_safe
    def _on_clicks_batch(self, lid, end, m):
        """A DetectorClicksBatch: checked as a whole (every window's checks), then each window
        delivered as a DetectorClicks would be."""
        self.tallies.received(common.topic_clicks_batch(lid, end), len(m.window_index))
        spec, settings, pairing = self.links[lid]
        n_set = settings.n_a if end == "a" else settings.n_b
        why = check_clicks_batch(m, lid, end, n_set, self.schedule.t_acq_ns,
                                 self.schedule.epoch_ns, self.max_clicks, self.batch_windows)
        if not why:
            why = future_problem(int(m.window_end_ns[-1]), self.get_clock().now().nanoseconds,
                                 "window_end_ns")
        why = why or _angles_problem(settings, end, m.setting_angles_deg)
        if why:
            self.stats.refuse("clicks", f"{lid}/{end} (batch): {why}")
            return
        self.stats.add("click_messages_received")
        self.stats.add("click_batches_received")
        for w, arrays in clicks_batch_windows(m):
            self._deliver(lid, end, w, arrays)
        self._send_rows(lid)

    def _deliver(self, lid, end, m, arrays):
        """One checked window of one end (a DetectorClicks or a batch's :class:`ClickWindow`)."""
        spec, settings, pairing = self.links[lid]
        got = pairing.deliver(end, int(m.window_index), int(m.sequence), (m, arrays))
        if got.refused:
            self.stats.refuse("clicks", f"{lid}/{end}: {got.refused}")
            return
        if got.restarted:
            self.stats.add("sequence_restarts")
            self.get_logger().warning(f"{lid}/{end}: sequence restarted at window "
                                      f"{m.window_index} (sequence {m.sequence})")
        if got.lost:
            self.stats.add("click_windows_lost", got.lost)
            self.get_logger().warning(f"{lid}/{end}: {got.lost} click window(s) lost "
                                      f"before sequence {m.sequence}")
        self.stats.add("clicks_received", len(m.time_tags_ps))
        self.stats.add("click_windows_received")
        if got.pair is not None:
            self._pair(lid, spec, settings, pairing, *got.pair)
        for i, ends in got.dropped:
            self.stats.add("windows_unpaired")
            self.get_logger().warning(f"{lid}: window {i} has only end {ends}; dropped unpaired")

    def _pair(self, lid, spec, settings, pairing, k, slot):
        (ma, (ta, sa, oa)), (mb, (tb, sb, ob)) = slot["a"], slot["b"]
        try:
            c = coincide_window(self.seed, lid, k,
                                (ta, sa, oa, ma.light_time_s, ma.light_time_rate),
                                (tb, sb, ob, mb.light_time_s, mb.light_time_rate), settings,
                                self.coincidence_window_s)
        except ValueError as e:
            self.stats.refuse("clicks", f"{lid}: window {k}: {e}")
            return
        pairing.closed(k)
        n_a, n_b = int(c.singles_a.sum()), int(c.singles_b.sum())
        acc = expected_accidentals(n_a, n_b, self.coincidence_window_s, self.schedule.t_acq_s)
        if self.batch_windows > 1:
            self._rows.setdefault(lid, []).append((
                int(ma.window_start_ns), int(ma.window_end_ns), int(k), int(ma.sequence),
                c.table, n_a, n_b, acc))
        else:
            self.pubs[lid].publish(counts_msg(
                lid, spec.scenario, "click", ma.window_start_ns, ma.window_end_ns, k,
                ma.sequence, settings, c.table, n_a, n_b, acc, self.coincidence_window_s))
            self.tally_out.published(common.topic_counts(lid))
        self.stats.add("windows_paired")
        self.last_end_ns = ma.window_end_ns

    def _send_rows(self, lid):
        """Publish the windows paired for ``lid`` (batches only): one CoincidenceCountsBatch
        per run of consecutive windows and sequence numbers."""
        rows = self._rows.pop(lid, None)
        if not rows:
            return
        spec, settings, _ = self.links[lid]
        run = [rows[0]]
        for r in rows[1:] + [None]:
            if r is not None and r[2] == run[-1][2] + 1 and r[3] == run[-1][3] + 1:
                run.append(r)
                continue
            self.pubs[lid].publish(counts_batch_msg(lid, spec.scenario, "click", settings, run,
                                                    self.coincidence_window_s))
            self.tally_out.published(common.topic_counts_batch(lid), len(run))
            self.stats.add("counts_batches_published")
            run = [r]

    @shutdown_safe
    def _release_held(self):
        """Send the held first tables of links whose reader has come (or waited enough)."""
        for held in self.pubs.values():
            if held.holding:
                held.poll()
        if self.end_ns is not None and not any(h.holding and h.held for h in self.pubs.values()):
            # the run ended: done once every window the emulators sent is paired
            self.done = self.tallies.complete([self._emulator] if self.links else ())

    def finish_run(self, end_ns: int) -> None:
        """The run ended at sim ``end_ns``: pair every click window the link emulators sent
        (their final tallies say how many) before this node exits (nodes/common/run.py)."""
        self.end_ns = int(end_ns)

    def finish_left(self) -> tuple:
        return "click windows", self.tallies.missing()

    def destroy_node(self):
        """At the stop: wait (at most TABLES_ACK_S) until bell_test has the tables sent, then
        publish the final tally and wait (at most TALLY_ACK_S) until its readers have it."""
        try:
            deadline = time.monotonic() + TABLES_ACK_S
            for held in self.pubs.values():
                left = max(0.0, deadline - time.monotonic())
                held.pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            if not self.tally_out.final(TALLY_ACK_S):
                self.get_logger().warning(f"final tally: not acknowledged by every reader "
                                          f"within {TALLY_ACK_S:g} s")
        except Exception as e:  # noqa: BLE001 - the context went away: the stop goes on
            self.get_logger().warning(f"final tally: {type(e).__name__}: {e}")
        super().destroy_node()

    def _publish_diagnostics(self):
        self.tally_out.publish()
        now = self.get_clock().now().nanoseconds
        lag = (now - self.last_end_ns) / 1e9 if self.last_end_ns is not None else float("nan")
        values = dict(self.stats.values(), links=len(self.links),
                      pending_windows=sum(len(p.pending) for _, _, p in self.links.values()),
                      lag_behind_sim_time_s=f"{lag:.3f}", sim_time_s=f"{now / 1e9:.3f}",
                      ephemeris_age_s=f"{self.planner.ephemeris_age_s:.1f}")
        level, message = OK, "ok"
        if self.stats.counts.get("click_windows_lost") or self.stats.counts.get("windows_unpaired"):
            level, message = WARN, "click windows lost or unpaired"
        if self.stats.refused:
            level, message = WARN, f"inputs refused: {self.stats.last_refusal}"
        stale, why = staleness(self.resolve_topic_name(common.TOPIC_EPHEMERIS),
                               self.planner.ephemeris_age_s)
        if stale > level:
            level, message = stale, why
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "coincidence", level, message, values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run(CoincidenceNode, args, executor="events")


if __name__ == "__main__":
    raise SystemExit(main())
