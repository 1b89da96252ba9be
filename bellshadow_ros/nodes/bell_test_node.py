"""bell_test: turns each link's coincidence tables into CHSH Bell tests.

A test is n_runs consecutive windows of one link (consecutive sequence numbers and window
indices); a sequence gap is reported as lost windows and a test never spans it. A test is
published every ``bell.publish_stride_runs`` runs (0: every n_runs runs, i.e. one test per
block of n_runs windows); statistics and verdicts come from :func:`core.bell.bell_test`.

Subscribes
  /links/geometry, /ground_stations   to know the links (core.emulation.plan_links, all satellites)
  /links/<id>/counts                  bellshadow_msgs/CoincidenceCounts, every planned link
Publishes
  /links/<id>/bell                    bellshadow_msgs/BellTest, per test
  /bell_tests                         bellshadow_msgs/BellTestArray, every link's latest, once a
                                      wall second
  /diagnostics                        once a wall second
"""

from __future__ import annotations

import collections

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from bellshadow_msgs.msg import (BellTest, BellTestArray, CoincidenceCounts, GroundStationArray,
                                 LinkGeometryArray)

from ..core import emulation as em
from ..core.bell import bell_test
from . import common
from .convert import time_msg
from .convert_links import (STREAM, TOPIC_BELL_TESTS, Stats, bell_msg, check_counts, counts_table,
                            settings_of_counts, shutdown_safe, topic_bell, topic_counts)
from .link_emulator_node import StationBook, load_link_config


class LinkTests:
    """Rolling state of one link."""

    def __init__(self, n_runs):
        self.runs = collections.deque(maxlen=n_runs)   # (msg, table)
        self.last_seq = None
        self.last_index = None
        self.windows_lost = 0
        self.since_publish = 0
        self.latest = None
        self.settings_key = None


class LinkPlanner:
    """Plans every link of the graph (all satellites) from /links/geometry and /ground_stations;
    calls ``on_link(spec, settings)`` once per new link."""

    def __init__(self, node, le_cfg, key_settings, stats, on_link):
        self.logger = node.get_logger()
        self.le = dict(le_cfg, satellite_ids=[])
        self.key_settings = key_settings
        self.stats = stats
        self.book = StationBook(stats)
        self.on_link = on_link
        self.satellites = []
        self.plan = {}
        self._key = None
        node.create_subscription(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, self._on_geometry,
                                 common.RELIABLE)
        node.create_subscription(GroundStationArray, common.TOPIC_GROUND_STATIONS,
                                 self._on_stations, common.LATCHED)

    def _on_stations(self, msg):
        self.book.update(msg)
        self._replan()

    def _on_geometry(self, msg):
        sats = sorted({g.end_a for g in msg.links if g.kind == 0})
        if sats != self.satellites:
            self.satellites = sats
            self._replan()

    def _replan(self):
        key = (tuple(self.satellites), self.book.version)
        if key == self._key:
            return
        self._key = key
        for spec in em.plan_links(self.le, self.satellites, list(self.book.stations.values())):
            try:
                settings = em.settings_for(spec, self.book.stations, self.key_settings)
            except ValueError as e:
                self.stats.refuse("link", f"{spec.link_id}: {e}")
                continue
            old = self.plan.get(spec.link_id)
            self.plan[spec.link_id] = (spec, settings)
            if old is None:
                self.on_link(spec, settings)
                self.logger.info(f"link {spec.link_id} ({spec.scenario}, {spec.mode} mode)")


class BellTestNode(Node):

    def __init__(self):
        super().__init__("bell_test")
        cfg, self.schedule = load_link_config(self, "bell_test")
        bell = cfg["bell"]
        self.n_runs = bell["n_runs"]
        self.n_sigma = bell["n_sigma"]
        self.stride = bell["publish_stride_runs"] or self.n_runs
        self.max_entries = bell["max_clicks_per_window"]
        self.stats = Stats(self.get_logger())
        self.links = {}
        self.bell_pubs = {}
        self.last_end_ns = None
        self.array_pub = self.create_publisher(BellTestArray, TOPIC_BELL_TESTS, common.RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.planner = LinkPlanner(self, cfg["link_emulator"], bell["key_settings"], self.stats,
                                   self._add_link)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_array, clock=wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.get_logger().info(f"n_runs {self.n_runs}, t_acq {self.schedule.t_acq_s:g} s, "
                               f"n_sigma {self.n_sigma:g}, a test every {self.stride} runs")

    def _add_link(self, spec, settings):
        lid = spec.link_id
        self.links[lid] = LinkTests(self.n_runs)
        self.bell_pubs[lid] = self.create_publisher(BellTest, topic_bell(lid), STREAM)
        self.create_subscription(CoincidenceCounts, topic_counts(lid),
                                 lambda m, lid=lid: self._on_counts(lid, m), STREAM)

    @shutdown_safe
    def _on_counts(self, lid, m):
        why = check_counts(m, lid, self.schedule.t_acq_ns, self.schedule.epoch_ns,
                           self.max_entries)
        if m.link_id != lid and m.link_id not in self.links:
            why = f"unknown link id {m.link_id!r} (on the topic of {lid!r})"
        if why:
            self.stats.refuse("counts", f"{lid}: {why}")
            return
        st = self.links[lid]
        if st.last_index is not None and m.window_index <= st.last_index:
            self.stats.refuse("counts", f"{lid}: window from the past: window {m.window_index} "
                              f"(sequence {m.sequence}) after window {st.last_index}")
            return
        if st.last_seq is not None and m.sequence <= st.last_seq:
            # a later window with a smaller sequence number: its publisher restarted
            self.stats.add("sequence_restarts")
            self.get_logger().warning(
                f"{lid}: sequence restarted ({st.last_seq} -> {m.sequence}) at window "
                f"{m.window_index}: its publisher restarted; the current test restarts")
            st.last_seq = None
            st.runs.clear()
            st.since_publish = 0
        try:
            settings = settings_of_counts(m)
        except ValueError as e:
            self.stats.refuse("counts", f"{lid}: settings: {e}")
            return
        table = counts_table(m)
        if st.last_seq is not None and m.sequence > st.last_seq + 1:
            lost = int(m.sequence - st.last_seq - 1)
            st.windows_lost += lost
            self.stats.add("windows_lost", lost)
            self.stats.add("gaps")
            self.get_logger().warning(
                f"{lid}: {lost} window(s) lost (sequence {st.last_seq} -> {m.sequence}); "
                f"the current test restarts")
            st.runs.clear()
            st.since_publish = 0
        elif st.last_index is not None and m.window_index != st.last_index + 1:
            st.runs.clear()                       # a new test block, not a loss
            st.since_publish = 0
        key = (settings.angles_a_deg, settings.angles_b_deg, settings.chsh_a, settings.chsh_b,
               settings.key_a, settings.key_b)
        if key != st.settings_key:
            st.runs.clear()
            st.since_publish = 0
            st.settings_key = key
        st.last_seq, st.last_index = int(m.sequence), int(m.window_index)
        st.runs.append((m, table))
        st.since_publish += 1
        self.stats.add("windows_received")
        self.last_end_ns = m.window_end_ns
        if len(st.runs) == self.n_runs and st.since_publish >= self.stride:
            self._publish_test(lid, st, settings)

    def _publish_test(self, lid, st, settings):
        tables = np.stack([t for _, t in st.runs])
        res = bell_test(tables, settings, self.n_sigma, self.schedule.t_acq_s)
        first, last = st.runs[0][0], st.runs[-1][0]
        msg = bell_msg(lid, last.scenario, last.source, res, first, last, st.windows_lost,
                       self.schedule.t_acq_s)
        self.bell_pubs[lid].publish(msg)
        st.latest = msg
        st.since_publish = 0
        self.stats.add("tests_published")
        self.stats.add("tests_passed", int(msg.passed))

    @shutdown_safe
    def _publish_array(self):
        tests = [st.latest for st in self.links.values() if st.latest is not None]
        if not tests:
            return
        msg = BellTestArray(tests=tests)
        msg.header.stamp = time_msg(max(t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
                                        for t in tests))
        self.array_pub.publish(msg)

    @shutdown_safe
    def _publish_diagnostics(self):
        now = self.get_clock().now().nanoseconds
        lag = (now - self.last_end_ns) / 1e9 if self.last_end_ns is not None else float("nan")
        lost = sum(st.windows_lost for st in self.links.values())
        values = dict(self.stats.values(), links=len(self.links), windows_lost_total=lost,
                      lag_behind_sim_time_s=f"{lag:.3f}", sim_time_s=f"{now / 1e9:.3f}",
                      last_window_end_s=(f"{self.last_end_ns / 1e9:.6f}"
                                         if self.last_end_ns is not None else "nan"))
        for lid, st in self.links.items():
            if st.windows_lost:
                values[f"windows_lost.{lid}"] = st.windows_lost
        level, message = common.OK, "ok"
        if lost:
            level, message = common.WARN, f"{lost} window(s) lost (sequence gaps)"
        if self.stats.refused:
            level, message = common.WARN, f"inputs refused: {self.stats.last_refusal}"
        common.publish_diagnostics(self, self.diag_pub, [
            common.diagnostic_status(self, "bell_test", level, message, values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return common.run(BellTestNode, args, executor="events")


if __name__ == "__main__":
    raise SystemExit(main())
