"""coincidence: pairs the two click streams of each click-mode link into coincidence tables.

Clicks come from the link emulator or from real hardware (a station marked
hardware_in_the_loop publishes its own end). Both ends of window k are paired with
:func:`core.emulation.coincide_window` (multi-click outcomes from the (seed, link, k) generator),
so every table is reproducible by the library. A table's sequence number is end a's.

Subscribes
  /links/geometry, /ground_stations   to know the click-mode links (all satellites)
  /links/<id>/clicks/a, .../b         bellshadow_msgs/DetectorClicks
Publishes
  /links/<id>/counts                  bellshadow_msgs/CoincidenceCounts, one per paired window
  /diagnostics                        once a wall second: rates, refused inputs, lost and
                                      unpaired windows, lag behind sim time
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from bellshadow_msgs.msg import CoincidenceCounts, DetectorClicks

from ..core import emulation as em
from . import common
from .bell_test_node import LinkPlanner
from .convert_links import (STREAM, Stats, check_clicks, clicks_arrays, counts_msg,
                            shutdown_safe, topic_clicks, topic_counts)
from .link_emulator_node import load_link_config

MAX_PENDING = 2048   # windows waiting for their other end, per link


class LinkPairing:
    def __init__(self, spec, settings):
        self.spec = spec
        self.settings = settings
        self.pending = {}                  # window index -> {end: (msg, arrays)}
        self.last_seq = {"a": None, "b": None}
        self.last_done = None              # last window index paired (or given up)
        self.lost = {"a": 0, "b": 0}
        self.last_index = {"a": None, "b": None}


class CoincidenceNode(Node):

    def __init__(self):
        super().__init__("coincidence")
        cfg, self.schedule = load_link_config(self, "coincidence")
        self.seed = cfg["seed"]
        self.tau_c_s = cfg["bell"]["coincidence_window_s"]
        self.max_clicks = cfg["bell"]["max_clicks_per_window"]
        self.stats = Stats(self.get_logger())
        self.links = {}
        self.pubs = {}
        self.last_end_ns = None
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.planner = LinkPlanner(self, cfg["link_emulator"], cfg["bell"]["key_settings"],
                                   self.stats, self._add_link)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.get_logger().info(f"coincidence window {self.tau_c_s:g} s, t_acq "
                               f"{self.schedule.t_acq_s:g} s")

    def _add_link(self, spec, settings):
        if spec.mode != em.MODE_CLICK:
            return
        lid = spec.link_id
        self.links[lid] = LinkPairing(spec, settings)
        self.pubs[lid] = self.create_publisher(CoincidenceCounts, topic_counts(lid), STREAM)
        for end in ("a", "b"):
            self.create_subscription(DetectorClicks, topic_clicks(lid, end),
                                     lambda m, lid=lid, end=end: self._on_clicks(lid, end, m),
                                     STREAM)

    @shutdown_safe
    def _on_clicks(self, lid, end, m):
        lk = self.links[lid]
        n_set = lk.settings.n_a if end == "a" else lk.settings.n_b
        why = check_clicks(m, lid, end, n_set, self.schedule.t_acq_ns, self.schedule.epoch_ns,
                           self.max_clicks)
        if not why:
            want = lk.settings.angles_a_deg if end == "a" else lk.settings.angles_b_deg
            if tuple(m.setting_angles_deg) != tuple(want):
                why = f"setting_angles_deg {tuple(m.setting_angles_deg)} differ from the link's {want}"
        if not why and lk.last_done is not None and m.window_index <= lk.last_done:
            why = f"window from the past: window {m.window_index} already closed"
        if not why and lk.last_index[end] is not None and m.window_index <= lk.last_index[end]:
            why = (f"window from the past: window {m.window_index} after window "
                   f"{lk.last_index[end]} of this end")
        if why:
            self.stats.refuse("clicks", f"{lid}/{end}: {why}")
            return
        if lk.last_seq[end] is not None and m.sequence <= lk.last_seq[end]:
            # a later window with a smaller sequence number: its publisher restarted
            self.stats.add("sequence_restarts")
            self.get_logger().warning(f"{lid}/{end}: sequence restarted ({lk.last_seq[end]} -> "
                                      f"{m.sequence}) at window {m.window_index}")
            lk.last_seq[end] = None
        if lk.last_seq[end] is not None and m.sequence > lk.last_seq[end] + 1:
            lost = int(m.sequence - lk.last_seq[end] - 1)
            lk.lost[end] += lost
            self.stats.add("click_windows_lost", lost)
            self.get_logger().warning(f"{lid}/{end}: {lost} click window(s) lost "
                                      f"(sequence {lk.last_seq[end]} -> {m.sequence})")
        lk.last_seq[end] = int(m.sequence)
        self.stats.add("clicks_received", len(m.time_tags_ps))
        self.stats.add("click_messages_received")
        k = int(m.window_index)
        slot = lk.pending.setdefault(k, {})
        slot[end] = (m, clicks_arrays(m))
        if len(slot) == 2:
            self._pair(lid, lk, k, slot)
        # each end's stream is in order: a window whose missing end has already delivered a
        # later window will never be paired; past the memory bound the oldest go first
        lk.last_index[end] = k
        stale = [i for i, sl in lk.pending.items()
                 if any(lk.last_index[e] is not None and lk.last_index[e] > i
                        for e in ("a", "b") if e not in sl)]
        if len(lk.pending) > MAX_PENDING:
            stale += sorted(lk.pending)[: len(lk.pending) - MAX_PENDING]
        for i in sorted(set(stale)):
            ends = "".join(sorted(lk.pending.pop(i)))
            self.stats.add("windows_unpaired")
            self.get_logger().warning(f"{lid}: window {i} has only end {ends}; dropped unpaired")

    def _pair(self, lid, lk, k, slot):
        (ma, (ta, sa, oa)), (mb, (tb, sb, ob)) = slot["a"], slot["b"]
        del lk.pending[k]
        try:
            c = em.coincide_window(self.seed, lid, k, (ta, sa, oa, ma.light_time_s, ma.light_time_rate),
                                   (tb, sb, ob, mb.light_time_s, mb.light_time_rate),
                                   lk.settings, self.tau_c_s)
        except ValueError as e:
            self.stats.refuse("clicks", f"{lid}: window {k}: {e}")
            return
        lk.last_done = k if lk.last_done is None else max(lk.last_done, k)
        n_a, n_b = int(c.singles_a.sum()), int(c.singles_b.sum())
        t_acq = self.schedule.t_acq_s
        self.pubs[lid].publish(counts_msg(
            lid, lk.spec.scenario, "click", ma.window_start_ns, ma.window_end_ns, k, ma.sequence,
            lk.settings, c.table, n_a, n_b, em.expected_accidentals(n_a, n_b, self.tau_c_s, t_acq),
            self.tau_c_s))
        self.stats.add("windows_paired")
        self.last_end_ns = ma.window_end_ns

    @shutdown_safe
    def _publish_diagnostics(self):
        now = self.get_clock().now().nanoseconds
        lag = (now - self.last_end_ns) / 1e9 if self.last_end_ns is not None else float("nan")
        values = dict(self.stats.values(), links=len(self.links),
                      pending_windows=sum(len(l.pending) for l in self.links.values()),
                      lag_behind_sim_time_s=f"{lag:.3f}", sim_time_s=f"{now / 1e9:.3f}")
        level, message = common.OK, "ok"
        if self.stats.counts.get("click_windows_lost") or self.stats.counts.get("windows_unpaired"):
            level, message = common.WARN, "click windows lost or unpaired"
        if self.stats.refused:
            level, message = common.WARN, f"inputs refused: {self.stats.last_refusal}"
        common.publish_diagnostics(self, self.diag_pub, [
            common.diagnostic_status(self, "coincidence", level, message, values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return common.run(CoincidenceNode, args, executor="events")


if __name__ == "__main__":
    raise SystemExit(main())
