"""Who may publish a stream: the graph uses a topic's messages only while its source alone
publishes there.

Each input stream has one source node: /links/geometry, /ground_stations and the ephemerides
the ephemeris; the emulated clicks and the count-level counts the link emulator; the
click-level counts the coincidence node; a hardware station's clicks the station's
``source_node``. The names come from the config's ``sources`` section (relative to the node's
namespace). While any other node (or a publisher the ROS graph cannot name yet) publishes on a
stream's topic, every message of that topic is refused with the name of the intruder: a
forged window can never reach a verdict, and the loss is counted (the sequence gap) instead of
silent. A shard of the source (``link_emulator_shard1of2``, ``core/shard.py``) is the source
of the topics it owns. Messages that arrive while a new publisher's node is not yet known to
the ROS graph (its discovery lags the data by a few milliseconds) are held, in order, up to
:data:`HOLD_MESSAGES` and :data:`HOLD_S`, and delivered or refused once it is. The check is
cheap per message: the topic's publishers are asked of the ROS graph only when the
subscription's matched-publisher count changes (a new writer is matched before its first sample
arrives), or every :data:`RECHECK_S` while the stream is refused.

A latched stream (transient local: /ground_stations) is published only when it changes, so a
refused message would never come again: once such a stream's refusal clears (its source alone
publishes there, say when a killed participant's lease has run out), the subscription is made
anew, and DDS delivers the source's latched message(s) to it.

A latched stream's late-joining reader does not always get the message its source published
before it matched (Fast DDS, eProsima/Fast-DDS#3822: a few percent of the time): a latched
stream that has heard nothing :data:`LATCHED_AGAIN_S` after its source's writer matched is
subscribed anew, until its first message comes (each new reader is another late joiner).

Why the whole topic and not only the intruder's messages: rclpy's EventsExecutor (which the
link nodes spin for speed) fails on callbacks that take a MessageInfo, so the publisher of a
single message (``publisher_gid``) is not known here. This is no authentication: without DDS
security (SROS2) a participant that takes a source's node name is trusted.
"""

from __future__ import annotations

import collections
import time

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy

from ...core.shard import is_shard_of
from .diagnostics import clip
from .run import shutdown_safe

#: The node name the ROS graph gives an endpoint before its node is known.
UNKNOWN = "_NODE_NAME_UNKNOWN_"
#: While a stream is refused, its topic's publishers are asked again at most this often, s.
RECHECK_S = 0.1
#: Messages held per topic while a publisher's node is unknown, and for how long at most, s.
HOLD_MESSAGES = 1024
HOLD_S = 5.0
#: A latched stream that has heard nothing this many wall seconds after its publisher matched
#: is subscribed anew (a late joiner that missed the latched message), s.
LATCHED_AGAIN_S = 2.0


def qualified(namespace: str, name: str) -> str:
    """``name`` fully qualified in ``namespace`` (a name starting with / is already)."""
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


class _Stream:
    __slots__ = ("topic", "source", "sub", "matched", "want", "problem", "checked_s", "unknown",
                 "held", "held_since_s", "deliver", "refuse", "make", "latched", "resend",
                 "heard", "matched_since_s", "again")

    def __init__(self, topic, source, deliver, refuse, latched):
        self.topic, self.source = topic, source
        self.deliver, self.refuse = deliver, refuse
        self.make = None           # () -> a new subscription of the stream
        self.latched = latched     # transient local: refused messages are not sent again
        self.resend = False        # a latched message was refused: subscribe anew once clear
        self.heard = False         # a message came (latched: its late-joiner delivery worked)
        self.matched_since_s = None   # latched, nothing heard: since when a publisher matched
        self.again = 0             # latched: times subscribed anew for a missed latched message
        self.unknown = False       # the problem is a publisher not yet known (hold, not refuse)
        self.held = collections.deque()
        self.held_since_s = 0.0
        self.sub = None
        self.matched = -1          # matched publishers at the last check
        self.want = None           # the source name at the last check
        self.problem = ""          # why the stream is refused ("" when it is not)
        self.checked_s = 0.0


class Sources:
    """Subscriptions that take a topic's messages only from its source node."""

    def __init__(self, node, names: dict):
        self._node = node
        ns = node.get_namespace()
        #: role (``ephemeris``, ``link_emulator``, ``coincidence``) -> fully qualified name
        self.of = {role: qualified(ns, n) for role, n in names.items()}
        self.streams = {}          # topic -> _Stream
        self._timer = node.create_timer(RECHECK_S, self._release,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def subscribe(self, msg_type, topic: str, source, callback, qos, refuse, what: str,
                  raw: bool = False):
        """``create_subscription`` of ``topic`` whose ``callback(msg)`` gets the messages while
        only ``source`` publishes there (a role of :attr:`of`, a fully qualified node name, or a
        function returning one at message time); the rest go to ``refuse(what, reason)``
        (:meth:`.diagnostics.Stats.refuse`).  With ``raw``, ``msg`` is the serialised bytes."""
        fq = self._node.resolve_topic_name(topic)

        def refused(why):
            st.resend = st.latched
            refuse(what, f"{fq}: {why}")
        st = _Stream(topic, source, shutdown_safe(callback), refused,
                     qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)
        self.streams[topic] = st

        def take(msg):
            st.heard = True
            why = self.problem(st)
            if st.held or (why and st.unknown):
                self._hold(st, msg)
                return
            if why:
                st.refuse(why)
                return
            st.deliver(msg)
        st.make = lambda: self._node.create_subscription(msg_type, topic, take, qos, raw=raw)
        st.sub = st.make()
        return st.sub

    def unsubscribe(self, topic: str) -> None:
        """Destroy the subscription of ``topic`` (held messages are dropped with it)."""
        st = self.streams.pop(topic, None)
        if st is not None:
            self._node.destroy_subscription(st.sub)

    def _hold(self, st: _Stream, msg) -> None:
        if not st.held:
            st.held_since_s = time.monotonic()
        if len(st.held) >= HOLD_MESSAGES:
            st.refuse(f"more than {HOLD_MESSAGES} messages held while a publisher is unknown")
            st.held.popleft()
        st.held.append(msg)
        self._flush(st)

    def _flush(self, st: _Stream) -> None:
        """Deliver or refuse the held messages of ``st`` once its publishers are known."""
        why = self.problem(st)
        if why and st.unknown and time.monotonic() - st.held_since_s < HOLD_S:
            return
        held, st.held = st.held, collections.deque()
        if why:
            st.refuse(f"{why} ({len(held)} held message(s) refused)")
            return
        for msg in held:
            st.deliver(msg)

    @shutdown_safe
    def _release(self) -> None:
        for st in list(self.streams.values()):    # a delivery may subscribe to more
            if st.held:
                self._flush(st)
            if st.resend and not st.held and not self.problem(st):
                self._resubscribe(st)
            elif st.latched and not st.heard:
                self._latched_again(st)

    def _latched_again(self, st: _Stream) -> None:
        """Subscribe to latched ``st`` anew once its publisher has matched LATCHED_AGAIN_S ago
        and nothing came (the late joiner's delivery was lost)."""
        if st.sub.get_publisher_count() == 0:
            st.matched_since_s = None
            return
        now = time.monotonic()
        if st.matched_since_s is None:
            st.matched_since_s = now
        elif now - st.matched_since_s >= LATCHED_AGAIN_S:
            self._node.destroy_subscription(st.sub)
            st.sub, st.matched, st.matched_since_s = st.make(), -1, None
            st.again += 1
            if st.again == 1:         # logged once: a publisher may have nothing latched yet
                self._node.get_logger().info(
                    f"{self._node.resolve_topic_name(st.topic)}: its latched message had not "
                    f"come {LATCHED_AGAIN_S:g} s after its publisher matched; subscribed anew "
                    "(until it comes)")

    def _resubscribe(self, st: _Stream) -> None:
        """Subscribe to latched ``st`` anew: DDS sends the new reader the source's latched
        message(s), which the old one refused."""
        self._node.destroy_subscription(st.sub)
        st.sub, st.matched, st.resend = st.make(), -1, False
        self._node.get_logger().info(
            f"{self._node.resolve_topic_name(st.topic)}: only its source publishes there now; "
            "subscribed anew to take the latched message(s) refused before")

    def problem(self, st: _Stream) -> str:
        """Why ``st``'s messages are refused now ("" when they are not)."""
        src = st.source() if callable(st.source) else st.source
        want = self.of.get(src, src)
        matched = st.sub.get_publisher_count()
        now = time.monotonic()
        if matched == st.matched and want == st.want and not (
                st.problem and now - st.checked_s >= RECHECK_S):
            return st.problem
        st.matched, st.want, st.checked_s = matched, want, now
        names = [qualified(e.node_namespace, e.node_name) if e.node_name != UNKNOWN else ""
                 for e in self._node.get_publishers_info_by_topic(st.topic)]
        others = sorted({n for n in names if n and not is_shard_of(n, want)})
        shards = sorted({n for n in names if n and n != want and is_shard_of(n, want)})
        st.unknown = False
        if len(shards) > 1 or (shards and want in names):
            st.problem = clip(f"{', '.join(shards)} all publish here: one shard owns a "
                              "topic (do the hosts' shard counts agree?)", 200)
        elif others:
            st.problem = clip(f"{', '.join(others)} also publish(es) here, and only {want} may: "
                              "the topic is refused while they do", 200)
        elif "" in names or len(names) < matched:
            st.unknown = True
            st.problem = (f"a publisher here stayed unknown to the ROS graph for {HOLD_S:g} s, "
                          f"and only {want} may publish")
        else:
            st.problem = ""
        return st.problem

    def intruded(self) -> dict:
        """``{topic: why}`` of every stream refused at its last check."""
        return {t: s.problem for t, s in self.streams.items() if s.problem}
