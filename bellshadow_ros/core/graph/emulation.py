"""What the link emulator keeps without ROS: the wait of newly planned links for their first
reader (:class:`ReaderWait`), the sequence numbers and the window tally (:class:`WindowLedger`)
the click windows held for their batch (:class:`ClickBatches`), the geometry rows a
window cannot use (:func:`unusable_links`) and the windows due at the run's end
(:func:`finish_until`, :func:`windows_left`).
"""

from __future__ import annotations

import time

import numpy as np

READER_WAIT_S = 2.0  # wall time a newly planned link waits for its first reader


class ReaderWait:
    """The window topics of newly planned links, each waiting (at most ``wait_s`` wall
    seconds from :meth:`add`) for its consumer: their first windows would go to nobody (the
    topics are volatile), so the emulation waits and then catches up instead. A click link's
    ``downstream`` topic (the tables coincidence makes of it) is waited for once, before."""

    def __init__(self, wait_s: float = READER_WAIT_S, clock=time.monotonic):
        self.wait_s, self._clock = wait_s, clock
        self.new_topics = {}     # topic -> wall time it was created, until it has a reader
        self.downstream = {}     # topic -> wall time first planned; None once waited for

    def add(self, topic: str) -> None:
        """A new window topic: its windows wait for its consumer."""
        self.new_topics[topic] = self._clock()

    def add_downstream(self, topic: str) -> None:
        """A click link's downstream topic (the first time it is planned: waited for once)."""
        self.downstream.setdefault(topic, self._clock())

    def waiting(self, downstream_reads, published, consumer_reads, warn) -> bool:
        """True while a downstream topic lacks its reader (``downstream_reads(topic)``) or a
        new topic whose publisher exists (``published(topic)``) its consumer
        (``consumer_reads(topic)``), for at most ``wait_s``; a topic waited for in vain is
        passed to ``warn(kind, topic)`` (kind ``"downstream"`` or ``"window"``) once, and a
        topic that lost its publisher is dropped."""
        now = self._clock()
        for topic, since in list(self.downstream.items()):
            if since is None:
                continue
            reads = downstream_reads(topic)
            if not reads and now - since <= self.wait_s:
                continue
            if not reads:
                warn("downstream", topic)
            self.downstream[topic] = None           # waited once: never again
        if any(v is not None for v in self.downstream.values()):
            return True
        for topic, since in list(self.new_topics.items()):
            pub = published(topic)
            if pub and now - since <= self.wait_s and not consumer_reads(topic):
                continue
            if pub and now - since > self.wait_s:
                warn("window", topic)
            del self.new_topics[topic]
        return bool(self.new_topics)


class WindowLedger:
    """Sequence numbers per (link id, end or ``"counts"``) and the windows published per
    window topic (fully qualified), the tally a recorder counts drops from."""

    def __init__(self):
        self.seq = {}            # (link id, end) -> next sequence number
        self.tally = {}          # window topic -> windows published

    def next_seq(self, link_id: str, end: str) -> int:
        """The next sequence number of ``(link_id, end)`` (spent: a window not sent is a gap)."""
        s = self.seq.get((link_id, end), 0)
        self.seq[(link_id, end)] = s + 1
        return s

    def next_seqs(self, link_id: str, end: str, n: int) -> int:
        """The first of the next ``n`` sequence numbers of ``(link_id, end)`` (all spent)."""
        s = self.seq.get((link_id, end), 0)
        self.seq[(link_id, end)] = s + int(n)
        return s

    def published(self, topic: str, windows: int) -> None:
        """``windows`` windows published on ``topic``."""
        self.tally[topic] = self.tally.get(topic, 0) + windows

    def forget_links(self, planned) -> None:
        """Release the sequence numbers of links no longer ``planned`` (a station left)."""
        for key in [key for key in self.seq if key[0] not in planned]:
            del self.seq[key]

    def columns(self) -> tuple:
        """``(topics, windows published)`` of the tally, topics sorted."""
        topics = sorted(self.tally)
        return topics, [self.tally[t] for t in topics]

    def stop_line(self, tally_acked: bool, unacked_topics: int, windows_ack_s: float,
                  tally_ack_s: float) -> str:
        """The log line of the stop: the windows published, and what was not acknowledged
        (the final tally within ``tally_ack_s``, window topics within ``windows_ack_s``)."""
        return (f"published {sum(self.tally.values())} windows on {len(self.tally)} topics"
                + ("" if tally_acked else f"; the final tally was not acknowledged by every "
                                          f"reader within {tally_ack_s:g} s")
                + (f"; {unacked_topics} window topics not acknowledged by every reader within "
                   f"{windows_ack_s:g} s" if unacked_topics else ""))


class ClickBatches:
    """Click windows of each (link id, end) held until ``size`` consecutive ones make a
    batch; a window not consecutive with those held sends them first."""

    def __init__(self, size: int):
        self.size = size
        self.held = {}           # key -> [row], row[0] the window index

    def add(self, key, row) -> list:
        """Hold ``row`` (its window index first); the batches of ``key`` now due, in order."""
        due = []
        held = self.held.get(key)
        if held and held[-1][0] != row[0] - 1:      # not consecutive: the held batch goes
            due.append(self.held.pop(key))
        held = self.held.setdefault(key, [])
        held.append(row)
        if len(held) >= self.size:
            due.append(self.held.pop(key))
        return due

    def drain(self) -> list:
        """Every batch held, ``[(key, rows)]``, and none held any more."""
        out = [(key, rows) for key, rows in self.held.items() if rows]
        self.held = {}
        return out


def unusable_links(values: np.ndarray, eta_total: np.ndarray, link_ids, samples) -> list:
    """The links of ``samples`` whose geometry row (``values``, one per ``link_ids``) has a
    value not finite or an ``eta_total`` outside 0..1: refused, the link not visible."""
    unusable = ~(np.isfinite(values).all(axis=1) & (eta_total >= 0.0) & (eta_total <= 1.0))
    if not unusable.any():
        return []
    return [lid for lid in (link_ids[i] for i in np.flatnonzero(unusable)) if lid in samples]


def finish_until(latest_ns, end_ns, step_ns: int, now_ns: int) -> int | None:
    """Sim ns up to which windows are due: sim time ``now_ns`` and the ``latest_ns`` geometry
    sample while the run goes on; once it ended at ``end_ns`` (announced after its geometry
    was acknowledged: the last sample is less than ``step_ns`` before the end), the end and
    the last sample, or None while that sample is still on its way (or none has come)."""
    if latest_ns is None:
        return None
    if end_ns is None:
        return min(now_ns, latest_ns)
    return min(end_ns, latest_ns) if latest_ns > end_ns - step_ns else None


def windows_left(schedule, last_k, latest_ns, end_ns: int, step_ns: int) -> int:
    """Active windows due up to the run's end ``end_ns`` not emulated after ``last_k``."""
    until = finish_until(latest_ns, end_ns, step_ns, end_ns) or end_ns
    if last_k is None:
        return len(schedule.due(-1, until))
    return len(schedule.due(last_k, until))
