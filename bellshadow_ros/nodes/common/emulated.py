"""The link emulator's topics and messages: the publishers a link plan needs
(:func:`planned_topics`), made, released and published to (:class:`WindowPublishers`), and
the count windows of a step published (:class:`CountsOut`: a CoincidenceCounts per window,
re-used, or one LinkCountsBatch of every link's).
"""

from __future__ import annotations

import numpy as np
import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from bellshadow_msgs.msg import (
    CoincidenceCounts,
    DetectorClicks,
    DetectorClicksBatch,
    LinkCountsBatch,
    WindowTally,
)

from ...core.graph.plan import MODE_COUNT
from ...core.graph.window import CountWindow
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
from .windows import clicks_batch_msg, counts_array, counts_batch_msg, counts_msg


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


def planned_topics(plan: dict, batch: bool, counts_batches: str | None = None) -> tuple:
    """``(publishers, downstream)`` of a link plan (link id -> (LinkSpec, settings)):
    ``{topic: (message type, wait)}`` (``wait``: its first windows wait for its consumer; a
    hardware end's emulated clicks do not) and the topics of the tables the coincidence node
    makes of the click links, which bell_test reads. With ``counts_batches`` (the shard's
    batched counts topic) every count link's windows go there."""
    pubs, downstream = {}, []
    for spec, _ in plan.values():
        if spec.mode == MODE_COUNT:
            if counts_batches:
                pubs[counts_batches] = (LinkCountsBatch, True)
            else:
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


class CountsOut:
    """Publishes the count windows of a processing step through ``send``
    (:meth:`WindowPublishers.send`), each with the link's next sequence number from
    ``ledger``: a CoincidenceCounts per window on links/<id>/counts, or, with
    ``batches_topic``, every link's windows of the step in one LinkCountsBatch there
    (:meth:`flush`, each link's consecutive windows one CoincidenceCountsBatch)."""

    def __init__(self, coincidence_window_s: float, schedule, ledger, send, stats,
                 batches_topic: str | None = None):
        self.coincidence_window_s = coincidence_window_s
        self.schedule, self.ledger, self.send, self.stats = schedule, ledger, send, stats
        self.batches_topic = batches_topic
        self._rows = {}          # link id -> (spec, settings, rows of the step)
        self._last = {}          # link id -> (spec, settings, its last CoincidenceCounts)

    def add(self, spec, settings, windows) -> None:
        """The count windows ``windows`` ((k, CountWindow) in order) of link ``spec``."""
        windows = list(windows)
        if windows:
            ks, cws = zip(*windows)
            self.add_columns(spec, settings, ks, np.stack([cw.table for cw in cws]),
                             [cw.singles_a for cw in cws], [cw.singles_b for cw in cws],
                             [cw.accidentals_expected for cw in cws])

    def add_columns(self, spec, settings, ks, tables, singles_a, singles_b, accidentals) -> None:
        """Count windows ``ks`` (in order) of link ``spec`` as columns: their tables stacked,
        singles and accidentals expected (:class:`~...core.graph.count_plane.RowWindows`)."""
        lid, n = spec.link_id, len(ks)
        ks = np.asarray(ks, dtype=np.int64)
        seqs = self.ledger.next_seqs(lid, "counts", n) + np.arange(n, dtype=np.int64)
        t0 = self.schedule.epoch_ns + ks * self.schedule.t_acq_ns
        cols = (t0, t0 + self.schedule.t_acq_ns, ks, seqs, tables, singles_a, singles_b,
                accidentals)
        if self.batches_topic:
            self._rows.setdefault(lid, (spec, settings, []))[2].append(cols)
            return
        for i in range(n):
            cw = CountWindow(tables[i], int(singles_a[i]), int(singles_b[i]),
                             float(accidentals[i]))
            if self.send(topic_counts(lid), self.message(spec, settings, int(t0[i]),
                                                         int(cols[1][i]), int(ks[i]),
                                                         int(seqs[i]), cw)):
                self.stats.add("counts_published")

    def add_rows(self, rows, ks, windows) -> None:
        """Windows ``ks`` of the links of ``rows`` (a CountRows), ``windows`` their
        RowWindows (core.graph.count_plane): each link's windows added as columns."""
        tables, sa, sb, acc = (np.stack(c, axis=1) for c in zip(*windows))
        for j, spec in enumerate(rows.specs):
            self.add_columns(spec, rows.settings[j], ks, tables[j], sa[j], sb[j], acc[j])

    def flush(self) -> None:
        """Publish the step's LinkCountsBatch (batched; nothing when no window was added)."""
        if not self._rows:
            return
        m, n, end_ns, first_k = LinkCountsBatch(), 0, 0, None
        for lid, (spec, settings, parts) in self._rows.items():
            cols = parts[0] if len(parts) == 1 else tuple(
                np.concatenate([np.asarray(p[i]) for p in parts]) for i in range(8))
            ks = cols[2]
            cuts = [0, *(np.flatnonzero(np.diff(ks) != 1) + 1).tolist(), len(ks)]
            for a, b in zip(cuts[:-1], cuts[1:]):    # each run of consecutive windows
                m.batches.append(counts_batch_msg(lid, spec.scenario, "count", settings,
                                                  tuple(c[a:b] for c in cols),
                                                  self.coincidence_window_s))
            n += len(ks)
            end_ns = max(end_ns, int(cols[1][-1]))
            first_k = int(ks[0]) if first_k is None else min(first_k, int(ks[0]))
        self._rows = {}
        m.header.stamp = time_msg(end_ns)
        if self.send(self.batches_topic, m, first_k=first_k, windows=n):
            self.stats.add("counts_published", n)
            self.stats.add("counts_batches_published")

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


def tally_msg(node, ledger, started_unix_ns: int, final: bool) -> WindowTally:
    """``node``'s WindowTally: the windows published so far per window topic (``ledger``)."""
    topics, published = ledger.columns()
    msg = WindowTally(node=node.get_fully_qualified_name(), started_unix_ns=started_unix_ns,
                      final=final, topics=topics, windows_published=published)
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def send_click_batch(send, stats, key, held) -> None:
    """Publish the windows ``held`` for ``key`` = (link id, end) as one DetectorClicksBatch
    through ``send`` (:meth:`WindowPublishers.send`)."""
    lid, end = key
    cols = list(zip(*held))
    msg = clicks_batch_msg(lid, end, held[0][6], cols[1], cols[2], cols[0], cols[3], cols[4],
                           cols[5], held[0][7], cols[8])
    if send(topic_clicks_batch(lid, end), msg, first_k=held[0][0], windows=len(held)):
        stats.add("clicks_messages_published")
        stats.add("clicks_published", len(msg.time_tags_ps))
