"""The link emulator's topics and messages: the publishers a link plan needs
(:func:`planned_topics`), made, released and published to (:class:`WindowPublishers`), and
the CoincidenceCounts of a count window, re-used (:class:`CountsMessages`).
"""

from __future__ import annotations

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from bellshadow_msgs.msg import CoincidenceCounts, DetectorClicks, DetectorClicksBatch

from ...core.graph.plan import MODE_COUNT
from .convert import time_msg
from .diagnostics import LogLimiter
from .names import (
    topic_clicks,
    topic_clicks_batch,
    topic_counts,
    topic_counts_batch,
    topic_emulated_clicks,
)
from .qos import STREAM
from .windows import counts_array, counts_msg


def hardware_ends(spec) -> tuple:
    """The ends of a click-mode link that a hardware-in-the-loop station publishes."""
    if spec.mode == MODE_COUNT:
        return ()
    return tuple(e for e in ("a", "b") if e not in spec.emulated_ends)


def clicks_topic(link_id: str, end: str, batch: bool):
    """``(message type, topic)`` of an emulated end's clicks: per window, or batches."""
    if batch:
        return DetectorClicksBatch, topic_clicks_batch(link_id, end)
    return DetectorClicks, topic_clicks(link_id, end)


def planned_topics(plan: dict, batch: bool) -> tuple:
    """``(publishers, downstream)`` of a link plan (link id -> (LinkSpec, settings)):
    ``{topic: (message type, wait)}`` (``wait``: its first windows wait for its consumer; a
    hardware end's emulated clicks do not) and the topics of the tables the coincidence node
    makes of the click links, which bell_test reads."""
    pubs, downstream = {}, []
    for spec, _ in plan.values():
        if spec.mode == MODE_COUNT:
            pubs[topic_counts(spec.link_id)] = (CoincidenceCounts, True)
            continue
        for end in spec.emulated_ends:
            msg_type, topic = clicks_topic(spec.link_id, end, batch)
            pubs[topic] = (msg_type, True)
        for end in hardware_ends(spec):
            pubs[topic_emulated_clicks(spec.link_id, end)] = (DetectorClicks, False)
        downstream.append(topic_counts_batch(spec.link_id) if batch
                          else topic_counts(spec.link_id))
    return pubs, downstream


class CountsMessages:
    """The CoincidenceCounts message of a count window: the link's last one with the
    window's fields set (a publish copies it; building a new one field by field costs about
    as much as publishing it)."""

    def __init__(self, coincidence_window_s: float):
        self.coincidence_window_s = coincidence_window_s
        self._last = {}          # link id -> (spec, settings, its last CoincidenceCounts)

    def message(self, spec, settings, t0, t1, k, seq, cw) -> CoincidenceCounts:
        lid = spec.link_id
        last = self._last.get(lid)
        if last is None or last[0] is not spec or last[1] is not settings:
            msg = counts_msg(lid, spec.scenario, "count", t0, t1, k, seq, settings, cw.table,
                             cw.singles_a, cw.singles_b, cw.accidentals_expected,
                             self.coincidence_window_s)
            self._last[lid] = spec, settings, msg
            return msg
        msg = last[2]
        msg.header.stamp = time_msg(t1)
        msg.window_start_ns, msg.window_end_ns = int(t0), int(t1)
        msg.window_index, msg.sequence = int(k), int(seq)
        msg.counts = counts_array(cw.table)
        msg.singles_a, msg.singles_b = int(cw.singles_a), int(cw.singles_b)
        msg.accidentals_expected = float(cw.accidentals_expected)
        return msg

    def forget_links(self, planned) -> None:
        """Drop the messages of links no longer ``planned``."""
        for lid in [lid for lid in self._last if lid not in planned]:
            del self._last[lid]


class WindowPublishers:
    """The window publishers of ``node`` by topic (``pubs``), as the plan needs them
    (:meth:`plan`); a new one whose windows wait for its consumer is added to ``readers``
    (core.graph.emulation.ReaderWait). :meth:`send` publishes and counts the windows in
    ``ledger``'s tally (core.graph.emulation.WindowLedger); ``stats``: the node's Stats."""

    def __init__(self, node, ledger, readers, stats):
        self.node, self.ledger, self.readers, self.stats = node, ledger, readers, stats
        self.pubs = {}               # topic -> publisher
        self._unsent = LogLimiter()

    def plan(self, wanted: dict) -> None:
        """Publishers for ``wanted`` (topic -> (message type, wait)); the others (a link that
        went away: a station left) are destroyed."""
        for topic, (msg_type, wait) in wanted.items():
            if topic not in self.pubs:
                self.pubs[topic] = self.node.create_publisher(msg_type, topic, STREAM)
                if wait:
                    self.readers.add(topic)
        for topic in set(self.pubs) - set(wanted):
            self.node.destroy_publisher(self.pubs.pop(topic))

    def send(self, topic: str, msg, first_k=None, windows: int = 1) -> bool:
        """Publish one window (or a batch of ``windows`` windows from ``first_k`` on; counted
        in the tally; 0: not a window topic). A publish that fails (a reader killed without
        leaving keeps a reliable keep-all history full until DDS drops it) counts the window
        as unsent and the emulation goes on: its sequence numbers are spent, so readers count
        the gap as lost."""
        node = self.node
        try:
            self.pubs[topic].publish(msg)
            if windows:
                self.ledger.published(node.resolve_topic_name(topic), windows)
            return True
        except _rclpy.RCLError as e:
            if not rclpy.ok():
                raise
            self.stats.add("windows_unsent")
            what = (f"window {msg.window_index}" if first_k is None else
                    f"batch of windows from {first_k}")
            line = self._unsent((topic,), f"{node.resolve_topic_name(topic)}: {what} "
                                          f"not sent ({e}); "
                                          "counted as unsent, its reader sees a gap")
            if line is not None:
                node.get_logger().warning(line)
            return False
