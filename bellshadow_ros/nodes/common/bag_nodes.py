"""The recorder's side nodes for its rosbag2 bag, as rosbag2's recorder does it: raw
subscriptions (the CDR bytes, never deserialised) on a node of their own
(``rerun_recorder_bag``), spun in a thread of their own, hand the bytes to the bag's writer;
the emulators' window tallies on another node and thread (``rerun_recorder_tally``: the bag's
thread may be many windows behind under load, and the final tallies must not wait behind it).

The bag is a ``viz.bag.BagLog`` (passed in: ``add_topic``, ``offer``, ``tally_state``,
``all_heard``); when its drain at the stop ends is :func:`core.graph.recording.drain_over`.
"""

from __future__ import annotations

import collections
import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from bellshadow_msgs.msg import (
    BellTest,
    CoincidenceCounts,
    CoincidenceCountsBatch,
    DetectorClicks,
    DetectorClicksBatch,
)

from ...core.graph.recording import BAG_DRAIN_S, BAG_SUBSCRIBE_S, drain_over

#: Per-link topics by kind (:func:`.names.per_link_kind`): (message type, ROS type name).
#: Every one goes to the bag; BellTest also to Rerun.
PER_LINK_TYPES = {
    "bell": (BellTest, "bellshadow_msgs/msg/BellTest"),
    "counts": (CoincidenceCounts, "bellshadow_msgs/msg/CoincidenceCounts"),
    "clicks": (DetectorClicks, "bellshadow_msgs/msg/DetectorClicks"),
    "counts_batch": (CoincidenceCountsBatch, "bellshadow_msgs/msg/CoincidenceCountsBatch"),
    "clicks_batch": (DetectorClicksBatch, "bellshadow_msgs/msg/DetectorClicksBatch")}

BAG_TAKE_BURST = 64   # messages taken from a topic in one hold of the GIL, after the first


def type_name(msg_type) -> str:
    """ROS type name of a message class, e.g. ``bellshadow_msgs/msg/Ephemeris``."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _side_node(node: Node, name: str, context: Context | None = None) -> Node:
    """A node beside ``node``, in its namespace (no global arguments: the ``__node``
    remapping is ``node``'s), in ``context`` (default: ``node``'s process-wide one)."""
    return Node(name, namespace=node.get_namespace(), use_global_arguments=False,
                start_parameter_services=False, enable_rosout=False, context=context)


def _own_context() -> Context:
    """A context of its own, so a DDS participant of its own: the tallies' reader does not
    share the receive queue that the bag's streams fill when the recorder falls behind (the
    per-link plane's hundreds of reliable streams, resent while unacknowledged, can keep it
    full for longer than an emulator holds its final tally)."""
    ctx = Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    return ctx


class BagNodes:
    """The bag's subscriptions (:meth:`record`) and the tallies' (:meth:`tallies`) of
    ``node``, each spun by a thread of its own; ``error(text)`` counts a failure."""

    def __init__(self, node: Node, bag, error):
        self.node, self.bag, self._error = node, bag, error
        self._bag_node = _side_node(node, "rerun_recorder_bag")
        self._bag_executor = EventsExecutor()     # no wait set rebuilt per message
        self._bag_executor.add_node(self._bag_node)
        self._heard = time.monotonic()
        self._new = collections.deque()   # subscriptions for the bag's thread to make
        self._drain_by = None
        self._tally_thread = None
        self._thread = threading.Thread(target=self._spin_bag, name="bag-subscriptions",
                                        daemon=True)
        self._thread.start()

    def record(self, msg_type, fq: str, qos, offered, summarise=None) -> None:
        """A raw subscription of topic ``fq`` on the bag's node (read with ``qos``; its
        publishers offer ``offered``, the bag's QoS) whose CDR bytes go to the bag's writer as
        they came, logged at their header stamp (sim time). ``summarise``: a handler of the
        deserialised message, for what the bag takes."""
        self.bag.add_topic(fq, type_name(msg_type), offered)

        def write(data, fq=fq):
            try:
                if self.bag.offer(fq, data) and summarise is not None:
                    summarise(deserialize_message(data, msg_type))
            except Exception as e:  # noqa: BLE001 - reported, the recording goes on
                self._error(f"{fq}: bag: {type(e).__name__}: {e}")

        subs = []

        def woken(data, write=write):    # the executor's callback: this one, then a burst
            self._heard = time.monotonic()
            write(data)
            sub = subs[0] if subs else None
            # what else waits on the topic, taken in one hold of the GIL
            for _ in range(BAG_TAKE_BURST if sub is not None else 0):
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, True)
                if got is None:
                    break
                write(got[0])
        # made by the bag's thread (it is not the one that waits behind Rerun's backlog)
        self._new.append(lambda: subs.append(self._bag_node.create_subscription(
            msg_type, fq, woken, qos, raw=True)))

    def tallies(self, msg_type, fq: str, qos, on_tally) -> None:
        """Subscribe ``on_tally`` to the emulators' tallies on topic ``fq``, on the tallies'
        node (``qos`` with a deep queue: every shard's latched tally is taken)."""
        self._tally_context = _own_context()
        self._tally_node = _side_node(self.node, "rerun_recorder_tally", self._tally_context)
        self._tally_node.create_subscription(
            msg_type, fq, on_tally, QoSProfile(depth=100, reliability=qos.reliability,
                                               durability=qos.durability))
        self._tally_executor = SingleThreadedExecutor(context=self._tally_context)
        self._tally_executor.add_node(self._tally_node)
        self._tally_stop = threading.Event()
        self._tally_thread = threading.Thread(target=self._spin_tally, name="bag-tallies",
                                              daemon=True)
        self._tally_thread.start()

    def _spin_tally(self) -> None:
        while not self._tally_stop.is_set():
            try:
                self._tally_executor.spin_once(timeout_sec=0.05)
            except Exception as e:  # noqa: BLE001 - the context went away, or one bad message
                self._error(f"tallies: {type(e).__name__}: {e}")
                if not rclpy.ok(context=self._tally_context):
                    return

    def _spin_bag(self) -> None:
        while True:
            until = time.monotonic() + BAG_SUBSCRIBE_S
            while self._new and time.monotonic() < until:
                try:
                    self._new.popleft()()
                except Exception as e:  # noqa: BLE001 - reported; the others go on
                    self._error(f"bag subscription: {type(e).__name__}: {e}")
            if self._drain_by is not None and drain_over(
                    time.monotonic(), self._drain_by, self._heard, self.bag.tally_state,
                    self.bag.all_heard):
                return
            try:
                self._bag_executor.spin_once(timeout_sec=0.05)
            except Exception as e:  # noqa: BLE001 - the context went away, or one bad callback
                self._error(f"bag subscriptions: {type(e).__name__}: {e}")
                if self._drain_by is not None:
                    return

    def stop(self) -> None:
        """Take what the bag's subscriptions still hold (until the drain is over, at most
        BAG_DRAIN_S) and stop their thread, then the tallies' thread and node (the bag's node
        goes last, :meth:`destroy`: destroying thousands of subscriptions takes seconds)."""
        self._drain_by = time.monotonic() + BAG_DRAIN_S
        self._thread.join(timeout=BAG_DRAIN_S + 1.0)
        if self._tally_thread is None:
            return
        self._tally_stop.set()
        self._tally_thread.join(timeout=1.0)
        if not self._tally_thread.is_alive():
            self._end_side_node(self._tally_executor, self._tally_node, "tally")
            self._tally_context.try_shutdown()

    def destroy(self) -> None:
        """Shut the bag's node down once its thread has ended."""
        if not self._thread.is_alive():
            self._end_side_node(self._bag_executor, self._bag_node, "bag")

    def _end_side_node(self, executor, node, what: str) -> None:
        """Shut down one of the side nodes (bag, tally) and its executor, once its thread has
        ended; a failure is only logged (the bag is written already)."""
        try:
            executor.shutdown(timeout_sec=0.5)
            node.destroy_node()
        except Exception as e:  # noqa: BLE001 - the bag is written already
            self.node.get_logger().warning(f"{what} node: {type(e).__name__}: {e}")
