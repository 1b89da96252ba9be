"""The rerun_recorder's per-link topics for its bag: found from the link plan (as the emulators
plan it), from the emulators' window tallies and by a topic scan, and subscribed to a few at a
time (:class:`LinkTopics`, a part of the node class)."""

from __future__ import annotations

import time

from bellshadow_msgs.msg import BellTest, WindowTally

from ...core.graph.plan import MODE_COUNT
from ...core.graph.recording import BAG_SUBSCRIBE_S
from .. import common
from .bag_nodes import PER_LINK_TYPES

#: Per-link topics recorded at most (2 per count-mode link).
MAX_LINK_TOPICS = 20000


class LinkTopics:
    """The node's per-link topics (``_link_topics``, ``_pending_topics``): the methods of the
    recorder node that find and subscribe them."""

    def _on_tally(self, msg: WindowTally) -> None:
        """An emulator's window tally (the tallies' thread): kept by the bag; a window topic
        it names that the recorder lacks is subscribed to (by the scan's timer)."""
        try:
            self.bag.tally(msg.node, msg.started_unix_ns, msg.final, list(msg.topics),
                           list(msg.windows_published))
        except ValueError as e:
            self.stats.error(f"{common.TOPIC_WINDOW_TALLY}: {e}")
            return
        ns = self.get_namespace()
        self._tally_topics.extend(t for t in msg.topics if t not in self._link_topics
                                  and common.per_link_kind(t, ns) not in (None, "bell"))

    def _scan_link_topics(self) -> None:
        while self._tally_topics:
            name = self._tally_topics.popleft()
            if name not in self._link_topics:
                self._pending_topics.setdefault(name, common.per_link_kind(
                    name, self.get_namespace()))
        for name, types in self.get_topic_names_and_types():
            if name in self._link_topics:
                continue
            kind = common.per_link_kind(name, self.get_namespace())
            if kind is None or PER_LINK_TYPES[kind][1] not in types:
                continue
            if kind != "bell" and self.bag is None:
                continue
            self._pending_topics.setdefault(name, kind)
        self._subscribe_pending()

    def _link_topic(self, name: str, kind: str) -> None:
        self._link_topics.add(name)
        if kind == "bell":     # bell_test's history: the tests before the topic was found too
            self._subscribe(BellTest, name, common.VERDICTS, self._on_bell_test)
        else:
            self._record(PER_LINK_TYPES[kind][0], name, common.STREAM)

    def _record_links(self, link_ids, satellite_ids=()) -> None:
        """With a bag: plan the links as the emulators do (core.graph.plan, from the
        satellites the geometry covers and the stations) and subscribe to each one's test and
        the window topics its mode uses, so that the bag has their windows and tests from the
        first (the topic scan and the emulators' tallies find the others)."""
        specs, error = self.plan.update(link_ids, self._plan_stations.values(), satellite_ids)
        if error:
            self.stats.last_error = error
        if specs is not None:
            le = self.cfg["link_emulator"]
            ns = self.get_namespace()
            # the window topics first (the bag's), then the tests (Rerun's and the bag's)
            # (batched: a count link's windows and tests are on the shards' batch topics)
            specs = [s for s in specs if not (self.batched and s.mode == MODE_COUNT)]
            rels = [rel for spec in specs for rel in common.window_topics(
                spec.mode, spec.link_id, le["click_batch_windows"] > 1)]
            rels += [common.topic_bell(spec.link_id) for spec in specs]
            for rel in rels:
                if len(self._link_topics) + len(self._pending_topics) >= MAX_LINK_TOPICS:
                    break
                name = self.resolve_topic_name(rel)
                if name not in self._link_topics:
                    self._pending_topics.setdefault(name, common.per_link_kind(name, ns))
        self._subscribe_pending()

    def _subscribe_pending(self) -> None:
        """Subscribe to the per-link topics waiting for it, for at most BAG_SUBSCRIBE_S wall
        seconds a call (a geometry of thousands of links would hold this thread, and a stop,
        for many seconds; the scan timer goes on with the rest)."""
        until = time.monotonic() + BAG_SUBSCRIBE_S
        while self._pending_topics and time.monotonic() < until:
            name, kind = next(iter(self._pending_topics.items()))
            del self._pending_topics[name]
            if name not in self._link_topics:
                self._link_topic(name, kind)
