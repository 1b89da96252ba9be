"""Record topics to a rosbag2 bag: MCAP storage and ``metadata.yaml``, written with `rosbags`
(a pure-Python rosbag2 library), so ``ros2 bag info/play``, Foxglove, Rerun's MCAP importer and
`rosbags` itself read it.

No rclpy here: the caller hands over CDR bytes as they came from the network, the ROS type
name (``bellshadow_msgs/msg/Ephemeris``), the offered QoS and a log time (the recorder gives sim
time). Message definitions and type hashes come from a rosbags typestore: the ROS 2 Kilted
standard types plus this project's messages, read from the installed ``bellshadow_msgs``.

A writer thread writes the bag (as rosbag2's recorder does): :meth:`BagLog.offer` only queues
the bytes with their log time (the header stamp: sim time, whatever the writer's backlog), and
counts each window of a per-link window topic as recorded or dropped (a sequence gap: never
heard; a full queue; not written when the bag closed). The windows published come from the
source as well: :meth:`BagLog.tally` takes a link emulator's own count per topic (its
``WindowTally``), so that the windows of a topic never heard, or heard too late, are dropped
windows too.
"""

from __future__ import annotations

import collections
import glob
import os
import struct
import sys
import threading
import time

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

__all__ = ["BagLog", "LINK_BATCH_TYPE", "WINDOW_LAYOUTS", "bag_typestore",
           "leading_stamp_ns", "link_batch_sequences", "qos", "window_sequences"]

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


#: Window messages by ROS type: (strings after the header, whether the window fields are arrays
#: of a batch). Their ``sequence`` increments by one per window per link and topic.
WINDOW_LAYOUTS = {"bellshadow_msgs/msg/CoincidenceCounts": (3, False),
                  "bellshadow_msgs/msg/DetectorClicks": (2, False),
                  "bellshadow_msgs/msg/CoincidenceCountsBatch": (3, True),
                  "bellshadow_msgs/msg/DetectorClicksBatch": (2, True)}


def window_sequences(cdr: bytes, n_strings: int, batch: bool) -> tuple:
    """The ``sequence`` numbers of a window message's CDR bytes (one, or a batch's), read
    without deserialising it: the header, ``n_strings`` strings, then the int64 window start,
    end and index and the uint64 sequence (each an array in a batch). ValueError when the bytes
    do not hold them."""
    try:
        order = "<" if cdr[1] & 1 else ">"

        def align(off, n):             # CDR aligns to the payload after the 4-byte encapsulation
            return off + (-(off - 4)) % n

        def length(off):
            off = align(off, 4)
            return off + 4, struct.unpack_from(order + "I", cdr, off)[0]

        off = 12                       # encapsulation, stamp sec and nanosec
        for _ in range(1 + n_strings):  # frame_id, then the message's strings
            off, n = length(off)
            off += n
        if not batch:
            return struct.unpack_from(order + "Q", cdr, align(off, 8) + 24)
        for _ in range(3):
            off, n = length(off)
            off = align(off, 8) + 8 * n
        off, n = length(off)
        if 8 * n > len(cdr):
            raise ValueError(f"{n} sequence numbers in {len(cdr)} bytes")
        return struct.unpack_from(f"{order}{n}Q", cdr, align(off, 8))
    except (struct.error, IndexError) as e:
        raise ValueError(f"not a window message ({e})") from None


#: The batched data plane's window message: many links' windows, sequence numbers per link.
LINK_BATCH_TYPE = "bellshadow_msgs/msg/LinkCountsBatch"


class _Cdr:
    """CDR bytes (XCDR1, as ROS 2 serialises them) read field by field, or skipped."""

    def __init__(self, cdr: bytes):
        self.b, self.order, self.off = cdr, "<" if cdr[1] & 1 else ">", 4

    def _align(self, n: int) -> None:        # to the payload after the 4-byte encapsulation
        self.off += (-(self.off - 4)) % n

    def skip(self, size: int, n: int = 1) -> None:
        self._align(size)
        self.off += size * n

    def count(self, size: int) -> int:
        """A sequence's length (checked against the bytes left, elements of ``size``)."""
        self._align(4)
        n = struct.unpack_from(self.order + "I", self.b, self.off)[0]
        self.off += 4
        if n * size > len(self.b) - self.off:
            raise ValueError(f"a sequence of {n} in {len(self.b)} bytes")
        return n

    def string(self) -> str:
        n = self.count(1)
        self.off += n
        return bytes(self.b[self.off - n:self.off - 1]).decode("utf-8", "replace")

    def array(self, size: int, fmt: str = "") -> tuple:
        """A sequence of ``size``-byte elements: skipped, or read as struct ``fmt``."""
        n = self.count(size)
        if n:
            self._align(size)
        values = struct.unpack_from(f"{self.order}{n}{fmt}", self.b, self.off) if fmt else ()
        self.off += size * n
        return values


def link_batch_sequences(cdr: bytes) -> list:
    """``[(link id, sequence numbers)]`` of a LinkCountsBatch's CDR bytes (each of its
    CoincidenceCountsBatch), read without deserialising it. ValueError when the bytes do not
    hold them."""
    try:
        r = _Cdr(cdr)
        r.skip(4, 2)
        r.string()                           # header: stamp, frame_id
        out = []
        for _ in range(r.count(1)):
            r.skip(4, 2)
            r.string()                       # the link's batch: header, link, scenario, source
            lid = r.string()
            r.string()
            r.string()
            for _ in range(3):               # window start, end, index
                r.array(8)
            seqs = r.array(8, "Q")
            r.skip(1, 2)                     # n_settings_a, n_settings_b
            for size in (8, 8, 1, 1, 1, 1, 4, 8, 8, 8):   # angles, CHSH, key, counts, ...
                r.array(size)
            r.skip(8)                        # coincidence_window_s
            out.append((lid, seqs))
        return out
    except (struct.error, IndexError) as e:
        raise ValueError(f"not a LinkCountsBatch ({e})") from None


class _Windows:
    """One window topic's tally: windows ``published`` (up to the last one heard, by their
    sequence numbers), ``recorded`` (written to the bag) and dropped: ``missed`` (a gap in the
    sequence numbers: never heard) or ``overflow`` (heard; the queue was full, or the bag
    closed first). ``published == recorded + missed + overflow`` once the queue is written."""

    __slots__ = ("published", "recorded", "missed", "overflow", "next_seq")

    def __init__(self):
        self.published = self.recorded = self.missed = self.overflow = 0
        self.next_seq = 0

    def heard(self, seqs) -> None:
        self.next_seq = self._heard(seqs, self.next_seq)

    def _heard(self, seqs, next_seq: int) -> int:
        for s in seqs:
            if s < next_seq:           # a restarted publisher begins again at 0
                next_seq = 0
            self.missed += s - next_seq
            self.published += s - next_seq + 1
            next_seq = s + 1
        return next_seq


class _LinkWindows(_Windows):
    """A batched window topic's tally (LinkCountsBatch): as :class:`_Windows`, each link's
    sequence numbers on their own."""

    __slots__ = ("next_by_link",)

    def __init__(self):
        super().__init__()
        self.next_by_link = {}

    def heard(self, pairs) -> None:
        for lid, seqs in pairs:
            self.next_by_link[lid] = self._heard(seqs, self.next_by_link.get(lid, 0))


class BagLog:
    """A rosbag2 bag (a directory: ``<name>_0.mcap`` and ``metadata.yaml``) being written;
    :meth:`close` writes the MCAP summary and the metadata (call it on stop). ``path`` must
    not exist yet (rosbag2's rule: a bag is never appended to)."""

    #: Bytes the writer thread may have queued; beyond, a message is dropped (and counted).
    MAX_QUEUED_BYTES = 256 * 2**20

    def __init__(self, path: str, fallback_ns: int = 0, max_queued_bytes: int | None = None):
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
        self._declared = {}                # topic -> (type name, offered QoS)
        self._defs = {}                    # type name -> (message definition, RIHS01 hash)
        self._io = threading.Lock()        # the MCAP writer, used from two threads
        self._layouts = {}                 # window topic -> (strings, batch)
        self.windows: dict[str, _Windows] = {}
        # the emulators' tallies: (node, started) -> (final, {topic: windows published})
        self._tallies: dict[tuple, tuple] = {}
        self.count = 0
        self.per_topic = {}
        self.dropped_messages = 0
        self.errors = 0
        self.last_error = ""
        self.last_stamp_ns = int(fallback_ns)
        self.max_queued_bytes = int(max_queued_bytes or self.MAX_QUEUED_BYTES)
        self._queue = collections.deque()
        self._queued_bytes = 0
        self._wake = threading.Condition()
        self._stop_by = None               # monotonic deadline of close()
        self._closed = False
        self._thread = threading.Thread(target=self._write_queued, name="bag-writer",
                                        daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, type_name: str, offered_qos: Qos | None = None) -> None:
        """Declare ``topic`` (fully qualified) of ROS type ``type_name``; again: no-op. The
        bag gets the topic with its first message (adding one costs milliseconds: a recorder
        declares thousands of per-link topics, many of which never carry a message)."""
        if topic in self._declared or self._closed:
            return
        self._declared[topic] = (type_name, offered_qos)
        self.per_topic[topic] = 0
        if type_name in WINDOW_LAYOUTS:
            self._layouts[topic] = WINDOW_LAYOUTS[type_name]
            self.windows[topic] = _Windows()
        elif type_name == LINK_BATCH_TYPE:
            self._layouts[topic] = LINK_BATCH_TYPE
            self.windows[topic] = _LinkWindows()

    def _connection(self, topic: str):
        """The bag's connection of a declared topic, added at its first message (writer
        thread)."""
        conn = self._connections.get(topic)
        if conn is None:
            type_name, offered_qos = self._declared[topic]
            if type_name not in self._defs:   # hashing a definition costs ~10 ms: once a type
                self._defs[type_name] = (
                    self.typestore.generate_msgdef(type_name, ros_version=2)[0],
                    self.typestore.hash_rihs01(type_name))
            msgdef, rihs01 = self._defs[type_name]
            conn = self._connections[topic] = self._writer.add_connection(
                topic, type_name, msgdef=msgdef, rihs01=rihs01,
                offered_qos_profiles=[offered_qos] if offered_qos is not None else [])
        return conn

    def offer(self, topic: str, cdr: bytes) -> bool:
        """Queue one serialized message of a declared topic for the writer thread, logged at
        its header stamp (a message without one: the newest stamp before it). False when it
        was dropped (the queue is full or the bag closed; its windows are counted)."""
        stamp = leading_stamp_ns(cdr)
        if stamp:
            self.last_stamp_ns = stamp
        n = 0                          # the message's windows
        layout = self._layouts.get(topic)
        if layout is not None:
            try:
                if layout == LINK_BATCH_TYPE:
                    pairs = link_batch_sequences(cdr)
                    n = sum(len(seqs) for _, seqs in pairs)
                else:
                    pairs = window_sequences(cdr, *layout)
                    n = len(pairs)
                self.windows[topic].heard(pairs)
            except ValueError as e:
                self.errors += 1
                self.last_error = f"{topic}: {e}"
        with self._wake:
            if self._stop_by is not None or \
                    self._queued_bytes + len(cdr) > self.max_queued_bytes:
                self.dropped_messages += 1
                if n:
                    self.windows[topic].overflow += n
                return False
            self._queue.append((topic, cdr, stamp or self.last_stamp_ns, n))
            self._queued_bytes += len(cdr)
            self._wake.notify()
        return True

    @property
    def queued(self) -> int:
        """Messages offered and not yet written."""
        return len(self._queue)

    def _write_queued(self) -> None:
        while True:
            with self._wake:
                while not self._queue and self._stop_by is None:
                    self._wake.wait()
                if not self._queue:
                    return                              # closing, everything written
                if self._stop_by is not None and time.monotonic() > self._stop_by:
                    for topic, cdr, _, n in self._queue:  # out of time: counted, not written
                        self.dropped_messages += 1
                        if n:
                            self.windows[topic].overflow += n
                    self._queue.clear()
                    return
                topic, cdr, log_ns, n = self._queue.popleft()
                self._queued_bytes -= len(cdr)
            try:
                with self._io:
                    self._writer.write(self._connection(topic), int(log_ns), bytes(cdr))
                self.count += 1
                self.per_topic[topic] += 1
                if n:
                    self.windows[topic].recorded += n
            except Exception as e:  # noqa: BLE001 - counted and reported; writing goes on
                self.errors += 1
                self.last_error = f"{topic}: {type(e).__name__}: {e}"
                if n:
                    self.windows[topic].overflow += n

    def tally(self, node: str, started_unix_ns: int, final: bool, topics, published) -> None:
        """A link emulator's tally (its ``WindowTally``): ``published[i]`` windows on
        ``topics[i]`` (fully qualified) since it started at ``started_unix_ns``; ``final``: its
        last, at its stop. Each run of each emulator keeps its newest tally; a topic's
        published windows are their sum over them. ValueError when the lists differ in length."""
        if len(topics) != len(published):
            raise ValueError(f"tally of {node}: {len(topics)} topics, {len(published)} counts")
        key = (str(node), int(started_unix_ns))
        old = self._tallies.get(key)
        if old is not None and old[0] and not final:
            return                     # a final tally is never replaced by an older one
        self._tallies[key] = (bool(final), {str(t): int(n) for t, n in zip(topics, published)})

    @property
    def tally_state(self) -> str:
        """``final`` (every emulator heard of sent its final tally), ``periodic`` (some tally,
        not every one final: an emulator was killed, or its stop was not heard) or ``none``."""
        if not self._tallies:
            return "none"
        return "final" if all(f for f, _ in self._tallies.values()) else "periodic"

    def tallied(self) -> dict:
        """Windows published per topic by the emulators' tallies (summed over them)."""
        out = {}
        for _, counts in list(self._tallies.values()):
            for t, n in counts.items():
                out[t] = out.get(t, 0) + n
        return out

    def all_heard(self) -> bool:
        """Every emulator's final tally is in, and every window it counts was heard (in the
        bag, queued or dropped from the queue): nothing more is on its way."""
        if self.tally_state != "final":
            return False
        empty = _Windows()
        return all(self.windows.get(t, empty).published >= n for t, n in self.tallied().items())

    def window_counts(self) -> dict:
        """Per window topic: windows ``published`` (the emulators' tally, or more: up to the
        last sequence number heard), ``recorded`` (in the bag) and ``dropped`` (``missed``:
        never heard, a gap in the sequence numbers; ``overflow``: heard, not written).
        ``unheard``: tallied windows after the last one heard (a topic never heard: all of
        them); while the bag is open they may still come, once it is closed they are missed,
        and then ``published == recorded + dropped`` on every topic."""
        tallied = self.tallied()
        empty = _Windows()
        out = {}
        for t in sorted(set(self.windows) | set(tallied)):
            w = self.windows.get(t, empty)
            published = max(w.published, tallied.get(t, 0))
            unheard = published - w.published
            missed = w.missed + (unheard if self._closed else 0)
            out[t] = {"published": published, "recorded": w.recorded,
                      "dropped": missed + w.overflow, "missed": missed, "overflow": w.overflow,
                      "unheard": 0 if self._closed else unheard}
        return out

    def close(self, timeout_s: float = 3.0) -> None:
        """Write what is queued (at most ``timeout_s``; the rest is counted as dropped), then
        the MCAP summary and footer and ``metadata.yaml``."""
        if self._closed:
            return
        with self._wake:
            self._stop_by = time.monotonic() + timeout_s
            self._wake.notify()
        self._thread.join()
        self._closed = True
        with self._io:
            self._writer.close()
