"""bell_test: turns each link's coincidence tables into CHSH Bell tests.

Tests are assembled per link by :class:`core.graph.assembly.LinkTestAssembly` on the
schedule's grid of window indices (a test period's n_runs active windows; continuous: test j
holds windows j * stride to j * stride + n_runs - 1, ``bell.publish_stride_runs``, 0: n_runs), so
the same seed gives the same tests however late the windows arrive; a sequence gap is reported
as lost windows, a test never spans it, and the windows of a test not made are counted
(``windows_in_no_test``); statistics and verdicts come from :func:`core.physics.bell.bell_test`.

Subscribes
  constellation/ephemeris,          to know the links (core.graph.plan.plan_links, the
  ground_stations                    shard's satellites)
  links/<id>/counts                  bellshadow_msgs/CoincidenceCounts, every planned link,
                                      from its source only (link_emulator or coincidence)
  links/<id>/counts_batch            bellshadow_msgs/CoincidenceCountsBatch instead, click-mode
                                      links when link_emulator.click_batch_windows > 1 (each
                                      window taken as a CoincidenceCounts would be)
  batches/counts                     bellshadow_msgs/LinkCountsBatch instead, every count-mode
                                      link (link_emulator.data_plane batched; shard k/N:
                                      batches/shard<k>of<N>/counts): each link's batch taken
                                      as on its counts_batch; a link not planned yet is held
                                      (at most UNPLANNED_HOLD_S) until it is
  link_emulator/windows_published,   the producers' window tallies: at its stop this node
  coincidence/windows_published      takes every window they name before it exits (at most
                                      core/graph/finish.py DRAIN_S), its tests acknowledged
Publishes
  links/<id>/bell                    bellshadow_msgs/BellTest, per test
  batches/bell                       bellshadow_msgs/BellTestArray instead, for the count-mode
                                      links (batched; shard k/N: batches/shard<k>of<N>/bell):
                                      the tests made of one LinkCountsBatch
  stations/<id>/bell                 bellshadow_msgs/BellTest, every test of the station's
                                      links (whatever satellite), each naming its link
  bell_tests                         bellshadow_msgs/BellTestArray, every link's latest, once a
                                      wall second (batched: of the links tested within the last
                                      RECENT_PERIODS test periods of sim time, not of every
                                      link ever tested: 100 000 links' tests a second)
  /diagnostics                        once a wall second

Names are relative to the node's namespace (``bellshadow launch --namespace``).
Parameters: every key of the bell and sources sections (``bell.n_runs``, ...), read-only;
``bellshadow params`` writes them as a --params-file.
"""


from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from bellshadow_msgs.msg import (
    BellTest,
    BellTestArray,
    CoincidenceCounts,
    CoincidenceCountsBatch,
    LinkCountsBatch,
)

from ..core.graph.assembly import LinkTestAssembly, settings_key
from ..core.graph.inputs import future_problem
from ..core.graph.plan import MODE_COUNT
from ..core.physics.bell import bell_test, test_at
from ..core.physics.scenarios import BATCHED
from . import common
from .common.convert import time_msg, time_ns
from .common.diagnostics import (
    OK,
    WARN,
    Stats,
    diagnostic_status,
    publish_diagnostics,
    staleness,
)
from .common.params import load_link_config
from .common.planner import PlanFollower
from .common.run import run, shutdown_safe
from .common.tallies import TallyReader
from .common.windows import (
    bell_msg,
    check_counts,
    check_counts_batch,
    counts_batch_windows,
    counts_table,
    settings_of_counts,
)

#: Wall seconds the stop waits (at most) for the readers of the tests published.
TESTS_ACK_S = 4.0
#: Batched: wall seconds a link's windows wait for the link to be planned here, and how many
#: windows may wait in all (the emulator plans from the geometry, this node from the
#: ephemerides: either may be first).
UNPLANNED_HOLD_S = 10.0
UNPLANNED_MAX_WINDOWS = 100_000
#: Batched: /bell_tests holds the latest test of the links tested within this many test
#: periods (sim time) of the newest test (the links in sight), not of every link ever tested.
RECENT_PERIODS = 2


class BellTestNode(Node):

    def __init__(self):
        super().__init__("bell_test")
        cfg, self.schedule = load_link_config(self, "bell_test")
        bell = cfg["bell"]
        self.n_runs = bell["n_runs"]
        self.n_sigma = bell["n_sigma"]
        self.stride = bell["publish_stride_runs"] or self.n_runs
        self.max_entries = bell["max_clicks_per_window"]
        self.batch_windows = cfg["link_emulator"]["click_batch_windows"]
        self.stats = Stats(self.get_logger())
        self.links = {}              # link id -> LinkTestAssembly
        self.latest = {}             # link id -> its latest BellTest message
        self.settings_seen = {}      # link id -> (settings fields, Settings) of its last window
        self.bell_pubs = {}
        self.station_pubs = {}       # station id -> (publisher, its link ids)
        self.link_stations = {}      # link id -> its station ids
        self.last_end_ns = None
        self.tallies = TallyReader(self)     # what the producers sent: taken at the stop
        self.array_pub = self.create_publisher(BellTestArray, common.TOPIC_BELL_TESTS,
                                               common.RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        self.batched = cfg["link_emulator"]["data_plane"] == BATCHED
        self.max_batch_windows = cfg["link_emulator"]["max_windows_per_tick"]
        period_s = max(cfg["link_emulator"]["test_period_s"],
                       self.n_runs * self.schedule.t_acq_s)
        self.recent_ns = int(RECENT_PERIODS * period_s * 1e9)
        self.unplanned = {}          # link id -> [(wall s, CoincidenceCountsBatch)] (batched)
        self.unplanned_windows = 0   # the windows held there
        self.tests_made = None       # batched: the tests of the LinkCountsBatch being taken
        self.tests_due = None        # batched: (link id, runs, settings) to test at once
        self.planner = PlanFollower(self, cfg, self.stats, self._add_link, self._drop_link)
        if self.batched:
            topic = common.topic_batches("counts", cfg["shard"])
            self.batches_pub = self.create_publisher(
                BellTestArray, common.topic_batches("bell", cfg["shard"]), common.VERDICTS)
            self.tallies.read(topic)
            self.planner.sources.subscribe(
                LinkCountsBatch, topic, "link_emulator",
                lambda m, topic=topic: self._on_link_batches(topic, m), common.STREAM,
                self.stats.refuse, "counts")
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.batched:
            self.create_timer(1.0, self._expire_unplanned, clock=wall)
        self.create_timer(1.0, self._publish_array, clock=wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.get_logger().info(f"n_runs {self.n_runs}, t_acq {self.schedule.t_acq_s:g} s, "
                               f"n_sigma {self.n_sigma:g}, a test every {self.stride} runs")

    def _add_link(self, spec, settings):
        lid = spec.link_id
        self.links[lid] = LinkTestAssembly(self.n_runs, self.stride, self.schedule)
        self.link_stations[lid] = spec.stations
        for sid in spec.stations:
            if sid not in self.station_pubs:
                self.station_pubs[sid] = (self.create_publisher(
                    BellTest, common.topic_station_bell(sid), common.VERDICTS), set())
            self.station_pubs[sid][1].add(lid)
        if spec.mode == MODE_COUNT and self.batched:
            self.tests_made, self.tests_due = [], []
            for _, sub in self.unplanned.pop(lid, []):
                self.unplanned_windows -= len(sub.window_index)
                self._take_batch(lid, sub)      # its windows that came before its plan
            self._flush_tests()
            return
        self.bell_pubs[lid] = self.create_publisher(BellTest, common.topic_bell(lid),
                                                    common.VERDICTS)
        if spec.mode != MODE_COUNT and self.batch_windows > 1:
            self.tallies.read(common.topic_counts_batch(lid))
            self.planner.sources.subscribe(
                CoincidenceCountsBatch, common.topic_counts_batch(lid), "coincidence",
                lambda m, lid=lid: self._on_counts_batch(lid, m), common.STREAM,
                self.stats.refuse, "counts")
            return
        topic = common.topic_counts(lid)
        self.tallies.read(topic)
        source = "link_emulator" if spec.mode == MODE_COUNT else "coincidence"
        self.planner.sources.subscribe(CoincidenceCounts, topic, source,
                                       lambda m, lid=lid: self._on_counts(lid, m), common.STREAM,
                                       self.stats.refuse, "counts")

    def _drop_link(self, lid):
        self.planner.sources.unsubscribe(common.topic_counts(lid))
        self.planner.sources.unsubscribe(common.topic_counts_batch(lid))
        if lid in self.bell_pubs:
            self.destroy_publisher(self.bell_pubs.pop(lid))
        for sid in self.link_stations.pop(lid, ()):
            pub, links = self.station_pubs[sid]
            links.discard(lid)
            if not links:
                self.destroy_publisher(self.station_pubs.pop(sid)[0])
        self.links.pop(lid, None)
        self.latest.pop(lid, None)
        self.settings_seen.pop(lid, None)

    @shutdown_safe
    def _on_counts(self, lid, m):
        self.tallies.received(common.topic_counts(lid))
        why = check_counts(m, lid, self.schedule.t_acq_ns, self.schedule.epoch_ns,
                           self.max_entries)
        if not why:
            why = future_problem(m.window_end_ns, self.get_clock().now().nanoseconds,
                                 "window_end_ns")
        if m.link_id != lid and m.link_id not in self.links:
            why = f"unknown link id {m.link_id!r} (on the topic of {lid!r})"
        settings = None
        if not why:
            settings, why = self._settings(lid, m)
        if why:
            self.stats.refuse("counts", f"{lid}: {why}")
            return
        self._add_window(lid, m, counts_table(m), settings)

    @shutdown_safe
    def _on_counts_batch(self, lid, m):
        self.tallies.received(common.topic_counts_batch(lid), len(m.window_index))
        self._take_batch(lid, m, self.batch_windows)

    @shutdown_safe
    def _on_link_batches(self, topic, m):
        """A LinkCountsBatch (batched): each link's batch taken as on its counts_batch (held
        while its link is not planned here); its tests go out as one BellTestArray."""
        self.tallies.received(topic, sum(len(b.window_index) for b in m.batches))
        self.tests_made, self.tests_due = [], []
        now = time.monotonic()
        for sub in m.batches:
            spec = self.planner.plan.get(sub.link_id, (None,))[0]
            if spec is None:
                self._hold_unplanned(sub, now)
            elif spec.mode != MODE_COUNT:
                self.stats.refuse("counts", f"{sub.link_id}: a click-mode link's windows "
                                            "in a count batch")
            else:
                self._take_batch(sub.link_id, sub)
        self._flush_tests()

    def _hold_unplanned(self, sub, now) -> None:
        if self.unplanned_windows + len(sub.window_index) > UNPLANNED_MAX_WINDOWS:
            self.stats.refuse("counts", f"{sub.link_id[:64]}: not a planned link, and "
                                        f"{self.unplanned_windows} windows already wait for "
                                        "their links")
            return
        self.unplanned.setdefault(sub.link_id, []).append((now, sub))
        self.unplanned_windows += len(sub.window_index)

    @shutdown_safe
    def _expire_unplanned(self) -> None:
        now = time.monotonic()
        for lid in [lid for lid, v in self.unplanned.items() if now - v[0][0] > UNPLANNED_HOLD_S]:
            n = sum(len(b.window_index) for _, b in self.unplanned.pop(lid))
            self.unplanned_windows -= n
            self.stats.refuse("counts", f"{lid[:64]}: {n} window(s) of a link not planned "
                                        f"here after {UNPLANNED_HOLD_S:g} s")

    def _flush_tests(self) -> None:
        """The tests due of the batch taken, computed together per settings (one bell_test
        call of stacked tables, the same results as one by one), then sent as one array."""
        due, self.tests_due = self.tests_due or [], None
        groups = {}
        for i, (_, runs, settings) in enumerate(due):
            groups.setdefault((settings, len(runs)), []).append(i)
        results = [None] * len(due)
        for idx in groups.values():
            tables = np.stack([np.stack([t for _, t in due[i][1]]) for i in idx])
            res = bell_test(tables, due[idx[0]][2], self.n_sigma, self.schedule.t_acq_s)
            for j, i in enumerate(idx):
                results[i] = test_at(res, j)
        for (lid, runs, _), res in zip(due, results):
            self._send_test(lid, runs, res)
        if self.tests_made:
            msg = BellTestArray(tests=self.tests_made)
            msg.header.stamp = self.tests_made[-1].header.stamp
            self.batches_pub.publish(msg)
        self.tests_made = None

    def _take_batch(self, lid, m, max_windows=None):
        """A CoincidenceCountsBatch: checked as a whole (every window's checks), then each
        window taken as a CoincidenceCounts would be."""
        why = check_counts_batch(m, lid, self.schedule.t_acq_ns, self.schedule.epoch_ns,
                                 self.max_entries, max_windows or self.max_batch_windows)
        if not why:
            why = future_problem(int(m.window_end_ns[-1]), self.get_clock().now().nanoseconds,
                                 "window_end_ns")
        settings = None
        if not why:
            settings, why = self._settings(lid, m)
        if why:
            self.stats.refuse("counts", f"{lid} (batch): {why}")
            return
        self.stats.add("counts_batches_received")
        runs = counts_batch_windows(m)
        bulk = self.links[lid].add_consecutive(
            [w.window_index for w, _ in runs], [w.sequence for w, _ in runs],
            settings_key(settings), runs)
        if bulk is None:        # a gap, a restart, a first window...: window by window
            for w, table in runs:
                self._add_window(lid, w, table, settings)
            return
        ready, unused = bulk    # the batch continues the link's stream: taken at once
        if unused:
            self.stats.add("windows_in_no_test", unused)
        self.stats.add("windows_received", len(runs))
        self.last_end_ns = runs[-1][0].window_end_ns
        for test_runs in ready:
            self._publish_test(lid, test_runs, settings)

    def _settings(self, lid, m):
        """``(Settings, "")`` the message declares, or ``(None, why)``; the settings of a
        link's windows repeat: checked once per link and settings."""
        fields = (tuple(m.setting_angles_a_deg), tuple(m.setting_angles_b_deg),
                  tuple(m.chsh_a), tuple(m.chsh_b), tuple(m.key_a), tuple(m.key_b))
        known = self.settings_seen.get(lid)
        if known is not None and known[0] == fields:
            return known[1], ""
        try:
            settings = settings_of_counts(m)
        except ValueError as e:
            return None, f"settings: {e}"
        self.settings_seen[lid] = fields, settings
        return settings, ""

    def _add_window(self, lid, m, table, settings):
        """One checked window (a CoincidenceCounts or a batch's :class:`CountsWindow`)."""
        added = self.links[lid].add(int(m.window_index), int(m.sequence), settings_key(settings),
                                    (m, table))
        if added.refused:
            self.stats.refuse("counts", f"{lid}: {added.refused}")
            return
        if added.restarted:
            self.stats.add("sequence_restarts")
            self.get_logger().warning(
                f"{lid}: sequence restarted at window {m.window_index} (sequence "
                f"{m.sequence}): its publisher restarted; the tests it cut are not made")
        if added.unused:
            self.stats.add("windows_in_no_test", added.unused)
        if added.unpublished:
            self.stats.add("windows_not_published", added.unpublished)
        if added.before_start:
            self.stats.add("windows_lost", added.lost)
            self.stats.add("windows_before_start", added.before_start)
            self.get_logger().warning(
                f"{lid}: {added.before_start} window(s) were published before the first this "
                f"node heard (sequence {m.sequence}): it restarted or started late; counted as "
                "lost; its tests begin at the next test of the schedule")
        elif added.lost:
            self.stats.add("windows_lost", added.lost)
            self.stats.add("gaps")
            self.get_logger().warning(
                f"{lid}: {added.lost} window(s) lost before sequence {m.sequence}; "
                "the tests that hold them are not made")
        self.stats.add("windows_received")
        self.last_end_ns = m.window_end_ns
        if added.ready:
            self._publish_test(lid, added.ready, settings)

    def _publish_test(self, lid, runs, settings):
        if self.tests_due is not None and lid not in self.bell_pubs:
            self.tests_due.append((lid, runs, settings))     # tested with the batch's others
            return
        tables = np.stack([t for _, t in runs])
        self._send_test(lid, runs, bell_test(tables, settings, self.n_sigma,
                                             self.schedule.t_acq_s))

    def _send_test(self, lid, runs, res):
        first, last = runs[0][0], runs[-1][0]
        msg = bell_msg(lid, last.scenario, last.source, res, first, last,
                       self.links[lid].windows_lost, self.schedule.t_acq_s)
        if lid in self.bell_pubs:
            self.bell_pubs[lid].publish(msg)
        elif self.tests_made is not None:
            self.tests_made.append(msg)
        for sid in self.link_stations[lid]:
            self.station_pubs[sid][0].publish(msg)
        self.latest[lid] = msg
        self.stats.add("tests_published")
        self.stats.add("tests_passed", int(msg.passed))

    def drained(self) -> bool:
        """At the stop: every window the producers' tallies name has been taken (run.py)."""
        return self.tallies.complete()

    def drain_left(self) -> tuple:
        return "windows", self.tallies.missing()

    def destroy_node(self):
        """At the stop: the tests published acknowledged by their readers (at most
        TESTS_ACK_S)."""
        try:
            deadline = time.monotonic() + TESTS_ACK_S
            pubs = [*self.bell_pubs.values(), *(p for p, _ in self.station_pubs.values()),
                    *([self.batches_pub] if self.batched else [])]
            for pub in pubs:
                left = max(0.0, deadline - time.monotonic())
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        except Exception as e:  # noqa: BLE001 - the context went away: the stop goes on
            self.get_logger().warning(f"tests' acknowledgements: {type(e).__name__}: {e}")
        super().destroy_node()

    @shutdown_safe
    def _publish_array(self):
        if self.batched and self.latest:     # the links tested lately, not every one ever
            newest = max(time_ns(t.header.stamp) for t in self.latest.values())
            old = [lid for lid, t in self.latest.items()
                   if newest - time_ns(t.header.stamp) > self.recent_ns]
            for lid in old:
                del self.latest[lid]
        tests = list(self.latest.values())
        if not tests:
            return
        msg = BellTestArray(tests=tests)
        msg.header.stamp = time_msg(max(time_ns(t.header.stamp) for t in tests))
        self.array_pub.publish(msg)

    @shutdown_safe
    def _publish_diagnostics(self):
        now = self.get_clock().now().nanoseconds
        lag = (now - self.last_end_ns) / 1e9 if self.last_end_ns is not None else float("nan")
        lost = sum(a.windows_lost for a in self.links.values())
        values = dict(self.stats.values(), links=len(self.links), windows_lost_total=lost,
                      lag_behind_sim_time_s=f"{lag:.3f}", sim_time_s=f"{now / 1e9:.3f}",
                      ephemeris_age_s=f"{self.planner.ephemeris_age_s:.1f}",
                      last_window_end_s=(f"{self.last_end_ns / 1e9:.6f}"
                                         if self.last_end_ns is not None else "nan"))
        for lid, a in self.links.items():
            if a.windows_lost:
                values[f"windows_lost.{lid}"] = a.windows_lost
        level, message = OK, "ok"
        if lost:
            level, message = WARN, f"{lost} window(s) lost (sequence gaps)"
        if self.stats.refused:
            level, message = WARN, f"inputs refused: {self.stats.last_refusal}"
        stale, why = staleness(self.resolve_topic_name(common.TOPIC_EPHEMERIS),
                               self.planner.ephemeris_age_s)
        if stale > level:
            level, message = stale, why
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "bell_test", level, message, values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run(BellTestNode, args, executor="events")


if __name__ == "__main__":
    raise SystemExit(main())
