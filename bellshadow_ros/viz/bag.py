"""Record topics to a rosbag2 bag: MCAP storage and ``metadata.yaml``, written with `rosbags`
(a pure-Python rosbag2 library), so ``ros2 bag info/play``, Foxglove, Rerun's MCAP importer and
`rosbags` itself read it.

No rclpy here: the caller hands over CDR bytes as they came from the network, the ROS type
name (``bellshadow_msgs/msg/Ephemeris``), the offered QoS and a log time (the recorder gives sim
time). Message definitions and type hashes come from a rosbags typestore: the ROS 2 Kilted
standard types plus this project's messages, read from the installed ``bellshadow_msgs``.
"""

from __future__ import annotations

import glob
import os
import struct
import sys

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

__all__ = ["BagLog", "bag_typestore", "leading_stamp_ns", "qos"]

#: The interface package of this project, whose .msg files the typestore learns.
MSGS_PACKAGE = "bellshadow_msgs"
_INFINITE = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)


def _share_dirs(package: str) -> list[str]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [d for d in (os.path.join(p, "share", package, "msg")
                        for p in prefixes + [sys.prefix]) if os.path.isdir(d)]


def bag_typestore():
    """A rosbags typestore of the ROS 2 Kilted types and every ``bellshadow_msgs`` message
    (FileNotFoundError when the package is not installed)."""
    store = get_typestore(Stores.ROS2_KILTED)
    dirs = _share_dirs(MSGS_PACKAGE)
    if not dirs:
        raise FileNotFoundError(f"{MSGS_PACKAGE}: no share/{MSGS_PACKAGE}/msg under "
                                "$AMENT_PREFIX_PATH or this Python's prefix")
    types = {}
    for path in sorted(glob.glob(os.path.join(dirs[0], "*.msg"))):
        name = os.path.splitext(os.path.basename(path))[0]
        with open(path, encoding="utf-8") as f:
            types.update(get_types_from_msg(f.read(), f"{MSGS_PACKAGE}/msg/{name}"))
    store.register(types)
    return store


def qos(reliable: bool, transient_local: bool, keep_all: bool, depth: int) -> Qos:
    """The offered QoS of a publisher, as rosbag2 stores it (``metadata.yaml``)."""
    return Qos(history=QosHistory.KEEP_ALL if keep_all else QosHistory.KEEP_LAST,
               depth=int(depth),
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                           else QosDurability.VOLATILE),
               deadline=_INFINITE, lifespan=_INFINITE, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=_INFINITE, avoid_ros_namespace_conventions=False)


def leading_stamp_ns(cdr: bytes) -> int:
    """The time a CDR message starts with, ns (a ``std_msgs/Header``'s stamp, or
    ``rosgraph_msgs/Clock``'s clock: every message the graph records starts so); 0 when the
    bytes are too short or the time is negative."""
    if len(cdr) < 12:
        return 0
    order = "<" if cdr[1] & 1 else ">"        # the encapsulation: CDR_LE (0x0001) or CDR_BE
    sec, nsec = struct.unpack_from(order + "iI", cdr, 4)
    return sec * 1_000_000_000 + nsec if sec >= 0 and nsec < 1_000_000_000 else 0


class BagLog:
    """A rosbag2 bag (a directory: ``<name>_0.mcap`` and ``metadata.yaml``) being written;
    :meth:`close` writes the MCAP summary and the metadata (call it on stop). ``path`` must
    not exist yet (rosbag2's rule: a bag is never appended to)."""

    def __init__(self, path: str):
        path = os.path.abspath(path)
        if os.path.exists(path):
            raise FileExistsError(f"{path} exists already (a bag is written anew, never "
                                  "appended to)")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        self.path = path
        self.typestore = bag_typestore()
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self.count = 0
        self.per_topic = {}
        self._closed = False

    def add_topic(self, topic: str, type_name: str, offered_qos: Qos | None = None) -> None:
        """Declare ``topic`` (fully qualified) of ROS type ``type_name``; again: no-op."""
        if topic in self._connections or self._closed:
            return
        self._connections[topic] = self._writer.add_connection(
            topic, type_name, typestore=self.typestore,
            offered_qos_profiles=[offered_qos] if offered_qos is not None else [])
        self.per_topic[topic] = 0

    def write(self, topic: str, cdr: bytes, log_time_ns: int) -> None:
        """One serialized message on a declared topic at ``log_time_ns`` (ns, Unix epoch)."""
        if self._closed:
            return
        self._writer.write(self._connections[topic], int(log_time_ns), bytes(cdr))
        self.count += 1
        self.per_topic[topic] += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()
