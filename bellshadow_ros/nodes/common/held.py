"""A publisher that holds its first messages until its consumer reads the topic.

Stream topics are volatile: what a new publisher sends before the node that uses it has
subscribed and matched is lost. The link emulator waits for its consumers before it emulates
a link; a node downstream (coincidence, whose tables bell_test reads) cannot wait for its
inputs, so it holds its output instead: at most ``wait_s`` wall seconds after the publisher
was made, or ``max_held`` messages, then it sends what it holds, in order, and never holds
again.
"""

from __future__ import annotations

import time

from ...core.shard import is_shard_of
from .sources import UNKNOWN


def consumer_reads(node, pub, consumer: str) -> bool:
    """``consumer`` (a fully qualified node name, or a shard of it) subscribes to ``pub``'s
    topic and the publisher has matched every reader the graph shows (discovery and matching
    are not one event); a reader whose node the graph cannot name yet may be the consumer."""
    infos = node.get_subscriptions_info_by_topic(pub.topic_name)
    names = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos}
    maybe = any(is_shard_of(n, consumer) for n in names) or any(
        i.node_name == UNKNOWN for i in infos)
    return maybe and pub.get_subscription_count() >= len(infos)


class HeldPublisher:
    """``publish`` like a publisher's; messages wait while ``consumer`` (a fully qualified
    node name, or a shard of it) does not read the topic, at most ``wait_s`` wall seconds."""

    def __init__(self, node, publisher, consumer: str, wait_s: float = 2.0,
                 max_held: int = 10000, clock=time.monotonic):
        self.node, self.pub, self.consumer = node, publisher, consumer
        self.wait_s, self.max_held, self._time = wait_s, max_held, clock
        self.since = clock()
        self.held = []
        self.holding = True

    def _consumer_reads(self) -> bool:
        return consumer_reads(self.node, self.pub, self.consumer)

    def poll(self) -> None:
        """Stop holding once the consumer reads (or the wait is over), sending what is held."""
        if not self.holding:
            return
        timed_out = self._time() - self.since > self.wait_s or len(self.held) >= self.max_held
        if not (timed_out or self._consumer_reads()):
            return
        if timed_out and self.held and not self._consumer_reads():
            self.node.get_logger().warning(
                f"{self.pub.topic_name}: no {self.consumer} read it after {self.wait_s:g} s; "
                f"sending the {len(self.held)} held messages to the readers there are")
        self.holding = False
        held, self.held = self.held, []
        for m in held:
            self.pub.publish(m)

    def publish(self, msg) -> None:
        self.poll()
        if self.holding:
            self.held.append(msg)
        else:
            self.pub.publish(msg)
