"""The window tallies between the link nodes: what a producer published per topic
(:class:`TallyWriter`: coincidence's tables; the link emulator keeps its own,
``core.graph.emulation.WindowLedger``), and what a node has yet to take of its producers'
windows (:class:`TallyReader`, over :class:`core.graph.finish.InputTally`)."""

from __future__ import annotations

from rclpy.duration import Duration

from bellshadow_msgs.msg import WindowTally

from ...core.graph.finish import InputTally
from .names import TOPIC_TABLES_TALLY, TOPIC_WINDOW_TALLY
from .qos import TALLY


class TallyReader:
    """The tallies of the link emulators and of coincidence (``WindowTally``, transient
    local) against the windows this node counts as received (:meth:`received`, per topic as
    the node names it: resolved here); :meth:`complete` and :meth:`missing` of the topics it
    reads (:meth:`read`)."""

    def __init__(self, node):
        self.node = node
        self.inputs = InputTally()
        self.topics = set()          # fully qualified topics this node reads
        for topic in (TOPIC_WINDOW_TALLY, TOPIC_TABLES_TALLY):
            node.create_subscription(WindowTally, topic, self._on_tally, TALLY)

    def _on_tally(self, msg) -> None:
        if msg.node == self.node.get_fully_qualified_name():
            return                           # its own (coincidence hears what it publishes)
        self.inputs.tally(msg.node, msg.final, list(msg.topics), list(msg.windows_published))

    def read(self, topic: str) -> None:
        self.topics.add(self.node.resolve_topic_name(topic))

    def received(self, topic: str, windows: int = 1) -> None:
        self.inputs.received(self.node.resolve_topic_name(topic), windows)

    def complete(self, require=()) -> bool:
        return self.inputs.complete(require, self.topics)

    def missing(self) -> int:
        return self.inputs.missing(self.topics)


class TallyWriter:
    """A producer's tally on ``coincidence/windows_published``: :meth:`published` per topic,
    :meth:`publish` about once a wall second (once something was published) and, final, at the
    stop (:meth:`final`: held until its readers have it, at most ``ack_s``)."""

    def __init__(self, node, started_unix_ns: int):
        self.node, self.started_unix_ns = node, started_unix_ns
        self.counts = {}
        self.pub = node.create_publisher(WindowTally, TOPIC_TABLES_TALLY, TALLY)

    def published(self, topic: str, windows: int = 1) -> None:
        name = self.node.resolve_topic_name(topic)
        self.counts[name] = self.counts.get(name, 0) + int(windows)

    def publish(self, final: bool = False) -> None:
        if not self.counts and not final:
            return
        topics = sorted(self.counts)
        msg = WindowTally(node=self.node.get_fully_qualified_name(),
                          started_unix_ns=self.started_unix_ns, final=final, topics=topics,
                          windows_published=[self.counts[t] for t in topics])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)

    def final(self, ack_s: float) -> bool:
        self.publish(final=True)
        return self.pub.wait_for_all_acked(Duration(seconds=ack_s))
