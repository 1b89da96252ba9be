"""LinkGeometryArray as serialised CDR, without one Python object per link.

rclpy builds, converts and reads a sequence of nested messages one Python object and one
checked field at a time: about 3 us a link each way, the cost that capped the count-mode graph
at the ephemeris' publication rate.  The layout of a LinkGeometryArray depends only on its
strings (frame id, link ids, end ids), which repeat from one instant to the next, so:

* :class:`GeometryEncoder` (the ephemeris) keeps the bytes of the last link set and writes the
  numbers of each instant into them with numpy; the node publishes the bytes;
* :class:`GeometryDecoder` (a raw subscription of the link emulator) recognises the layout of
  the last message by its string bytes and reads the numbers with numpy; any other message is
  parsed once, with every length checked (a malformed one raises ValueError).

The encoding is plain CDR version 1, little endian (encapsulation ``00 01``), as rmw_fastrtps
serialises this type; a message in any other encoding is read through rclpy
(``deserialize_message``).  test_geometry_cdr checks both against rclpy's serialisation.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

#: Encapsulation header of plain CDR (XCDR1), little endian.
CDR_LE = b"\x00\x01\x00\x00"
#: The float64 fields of LinkGeometry, in message order: four after ``kind``, five after
#: ``visible``.
F64_FIELDS = ("range_m", "range_rate_mps", "elevation_rad", "azimuth_rad",
              "light_time_s", "eta_diffraction", "eta_atmosphere", "eta_detector", "eta_total")
_COL = {name: i for i, name in enumerate(F64_FIELDS)}
_HEAD = 4              # CDR alignment counts from the end of the encapsulation header
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
#: The byte offsets of a link's 72 float64 bytes from the offsets of its two runs of doubles.
_RUN_A, _RUN_B = np.arange(32), np.arange(40)


def _align(pos: int, n: int) -> int:
    """``pos`` (an absolute offset) rounded up to a multiple of ``n`` from the CDR origin."""
    return _HEAD + -(-(pos - _HEAD) // n) * n


class GeometryColumns(NamedTuple):
    """One LinkGeometryArray as columns (n links); ``values`` (n, 9) float64 in the order of
    :data:`F64_FIELDS` (SI units, radians)."""
    stamp_ns: int
    frame_id: str
    link_ids: list
    end_a: list
    end_b: list
    kind: np.ndarray         # uint8
    visible: np.ndarray      # bool
    values: np.ndarray
    layout: object           # the same object for every message of the same strings

    def column(self, name: str) -> np.ndarray:
        return self.values[:, _COL[name]]


class _Layout:
    """Where the numbers of a LinkGeometryArray with given strings sit in its bytes."""

    def __init__(self, frame_id: str, link_ids, end_a, end_b):
        self.frame_id = frame_id
        self.link_ids, self.end_a, self.end_b = list(link_ids), list(end_a), list(end_b)
        self.memo = {}       # per-layout results a reader caches (link checks)
        buf = bytearray(CDR_LE + bytes(8))          # encapsulation, stamp sec and nanosec
        skel = []                                    # (start, end) of the string bytes

        def put_string(text: str) -> None:
            raw = text.encode("utf-8") + b"\0"
            buf.extend(bytes(_align(len(buf), 4) - len(buf)))
            start = len(buf)
            buf.extend(_U32.pack(len(raw)) + raw)
            skel.append((start, len(buf)))

        put_string(frame_id)
        buf.extend(bytes(_align(len(buf), 4) - len(buf)))
        skel.append((len(buf), len(buf) + 4))
        buf.extend(_U32.pack(len(self.link_ids)))
        n = len(self.link_ids)
        off_kind, off_a, off_vis, off_b = (np.empty(n, np.int64) for _ in range(4))
        for k, strings in enumerate(zip(self.link_ids, self.end_a, self.end_b)):
            for s in strings:
                put_string(s)
            off_kind[k] = len(buf)
            off_a[k] = _align(len(buf) + 1, 8)
            off_vis[k] = off_a[k] + 32
            off_b[k] = _align(int(off_vis[k]) + 1, 8)
            buf.extend(bytes(int(off_b[k]) + 40 - len(buf)))
        self.template = np.frombuffer(bytes(buf), np.uint8)
        self.size = len(buf)
        self.off_kind, self.off_visible = off_kind, off_vis
        self.f64_index = np.concatenate([off_a[:, None] + _RUN_A, off_b[:, None] + _RUN_B],
                                        axis=1)              # (n, 72)
        self.skeleton_index = np.concatenate(
            [np.arange(a, b) for a, b in skel]) if skel else np.empty(0, np.int64)
        self.skeleton = self.template[self.skeleton_index]

    def same_strings(self, frame_id, link_ids, end_a, end_b) -> bool:
        return (frame_id == self.frame_id and link_ids == self.link_ids
                and end_a == self.end_a and end_b == self.end_b)

    def matches(self, raw: np.ndarray) -> bool:
        """True when the bytes ``raw`` have this layout (same size and string bytes)."""
        return raw.size == self.size and np.array_equal(raw[self.skeleton_index], self.skeleton)


class GeometryEncoder:
    """Serialised LinkGeometryArray messages of one topic's link sets (the layout of the last
    link set is kept: the strings are written once, the numbers of each instant into them)."""

    def __init__(self):
        self._layout = None

    def encode(self, links, unix_ns: int, frame_id: str) -> bytes:
        """The CDR bytes of the LinkGeometryArray of :class:`~...core.graph.links.LinkSet`
        ``links`` stamped ``unix_ns`` (ns since the Unix epoch) in ``frame_id``."""
        lay = self._layout
        if lay is None or not lay.same_strings(frame_id, links.link_ids, links.end_a,
                                               links.end_b):
            lay = self._layout = _Layout(frame_id, links.link_ids, links.end_a, links.end_b)
        buf = lay.template.copy()
        sec, nsec = divmod(int(unix_ns), 1_000_000_000)
        buf[4:12] = np.frombuffer(_STAMP.pack(sec, nsec), np.uint8)
        n = len(lay.link_ids)
        if n:
            values = np.empty((n, len(F64_FIELDS)), "<f8")
            for i, name in enumerate(F64_FIELDS):
                values[:, i] = getattr(links, name)
            buf[lay.f64_index] = values.view(np.uint8)
            buf[lay.off_kind] = np.asarray(links.kind, np.uint8)
            buf[lay.off_visible] = np.asarray(links.visible, bool)
        return buf.tobytes()


class GeometryDecoder:
    """Columns of serialised LinkGeometryArray messages (a raw subscription's bytes); the
    layout of the last message is kept, so a message with the same strings costs a few numpy
    gathers."""

    def __init__(self):
        self._layout = None

    def decode(self, data: bytes) -> GeometryColumns:
        """:class:`GeometryColumns` of ``data``; ValueError when it is not a LinkGeometryArray."""
        data = bytes(data)
        if data[:4] != CDR_LE:
            return _columns_of_message(data)
        raw = np.frombuffer(data, np.uint8)
        lay = self._layout
        if lay is None or not lay.matches(raw):
            lay = self._layout = _Layout(*_parse_strings(data))
            if not lay.matches(raw):           # a layout rebuilt from the message's strings
                raise ValueError("inconsistent string lengths")
        sec, nsec = _STAMP.unpack_from(data, 4)
        n = len(lay.link_ids)
        values = raw[lay.f64_index].view("<f8").reshape(n, len(F64_FIELDS)).astype(float)
        return GeometryColumns(sec * 1_000_000_000 + nsec, lay.frame_id, lay.link_ids,
                               lay.end_a, lay.end_b, raw[lay.off_kind].copy(),
                               raw[lay.off_visible] != 0, values, lay)


def _parse_strings(data: bytes):
    """``(frame_id, link_ids, end_a, end_b)`` of plain-CDR LinkGeometryArray bytes, every
    length checked against the size (ValueError)."""
    size = len(data)

    def u32(pos):
        if pos + 4 > size:
            raise ValueError(f"truncated at byte {pos} of {size}")
        return _U32.unpack_from(data, pos)[0]

    def string(pos):
        pos = _align(pos, 4)
        n = u32(pos)
        pos += 4
        if n == 0:
            return "", pos
        if pos + n > size or data[pos + n - 1] != 0:
            raise ValueError(f"bad string of length {n} at byte {pos} of {size}")
        try:
            return data[pos:pos + n - 1].decode("utf-8"), pos + n
        except UnicodeDecodeError as e:
            raise ValueError(f"string at byte {pos}: {e}") from None

    frame_id, pos = string(12)
    pos = _align(pos, 4)
    count = u32(pos)
    pos += 4
    if count * 84 > size - pos:          # a link takes 3 * 4 + 1 + 32 + 1 + 40 bytes at least
        raise ValueError(f"{count} links cannot fit in {size} bytes")
    ids, ends_a, ends_b = [], [], []
    for _ in range(count):
        for out in (ids, ends_a, ends_b):
            s, pos = string(pos)
            out.append(s)
        pos = _align(_align(pos + 1, 8) + 33, 8) + 40
        if pos > size:
            raise ValueError(f"truncated at link {len(ids) - 1}")
    return frame_id, ids, ends_a, ends_b


def _columns_of_message(data: bytes) -> GeometryColumns:
    """Columns of a LinkGeometryArray in an encoding other than plain little-endian CDR, read
    through rclpy."""
    from rclpy.serialization import deserialize_message

    from bellshadow_msgs.msg import LinkGeometryArray
    try:
        msg = deserialize_message(data, LinkGeometryArray)
    except Exception as e:                 # rclpy raises its own types on malformed bytes
        raise ValueError(f"not a LinkGeometryArray: {e}") from None
    links = msg.links
    values = np.array([[getattr(g, f) for f in F64_FIELDS] for g in links],
                      float).reshape(len(links), len(F64_FIELDS))
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return GeometryColumns(stamp, msg.header.frame_id, [g.link_id for g in links],
                           [g.end_a for g in links], [g.end_b for g in links],
                           np.array([g.kind for g in links], np.uint8),
                           np.array([g.visible for g in links], bool), values, None)
