"""Record topics to a rosbag2-compatible MCAP file (profile ros2, schemas ros2msg, CDR data).

No rclpy here: the caller hands over CDR bytes (``rclpy.serialization.serialize_message``) and
the ROS type name (``bellshadow_msgs/msg/Ephemeris``); message definitions are read from the
installed interface packages (``share/<pkg>/msg/<Name>.msg``) and concatenated with their
dependencies the way rosbag2 does, so ``ros2 bag info/play`` and Foxglove can read the file.
"""

from __future__ import annotations

import os
import re
import sys
import time

from mcap.writer import CompressionType, Writer

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}
_SEPARATOR = "=" * 80


def _msg_file(pkg: str, name: str) -> str:
    """``<prefix>/share/<pkg>/msg/<name>.msg`` from $AMENT_PREFIX_PATH, else this venv."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        path = os.path.join(prefix, "share", pkg, "msg", f"{name}.msg")
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(f"message definition {pkg}/msg/{name}.msg not found under "
                            f"{', '.join(prefixes + [sys.prefix])}")


def _field_types(text: str, pkg: str) -> list[str]:
    """Complex field types ("pkg/Name") a .msg text refers to, in order of appearance."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()  # "type name [default]" or "type NAME = value" (primitives only)
        base = re.sub(r"\[.*\]$", "", parts[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in _PRIMITIVES:
            continue
        if base == "Header":
            base = "std_msgs/Header"
        if "/" not in base:
            base = f"{pkg}/{base}"
        out.append(base.replace("/msg/", "/"))
    return out


def message_definition(type_name: str) -> str:
    """The ros2msg definition of ``pkg/msg/Name`` with every dependency appended
    (``====...`` + ``MSG: pkg/Name`` blocks, each dependency once)."""
    pkg, _, name = type_name.partition("/msg/") if "/msg/" in type_name else \
        type_name.partition("/")
    with open(_msg_file(pkg, name), encoding="utf-8") as f:
        main = f.read()
    blocks, seen, todo = [], set(), _field_types(main, pkg)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split("/")
        with open(_msg_file(dpkg, dname), encoding="utf-8") as f:
            text = f.read()
        blocks.append(f"{_SEPARATOR}\nMSG: {dep}\n{text}")
        todo.extend(_field_types(text, dpkg))
    return "\n".join([main.rstrip("\n")] + [b.rstrip("\n") for b in blocks]) + "\n"


class McapLog:
    """An MCAP file being written; :meth:`close` writes the summary (call it on stop)."""

    def __init__(self, path: str):
        os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
        self.path = path
        self._file = open(path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="bellshadow rerun_recorder")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.count = 0
        self._closed = False

    def add_topic(self, topic: str, type_name: str, qos_yaml: str = "") -> None:
        """Declare a topic of ROS type ``type_name`` (e.g. ``bellshadow_msgs/msg/Ephemeris``)."""
        if topic in self._channels:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg",
                data=message_definition(type_name).encode())
        metadata = {"offered_qos_profiles": qos_yaml} if qos_yaml else {}
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata=metadata)
        self._seq[topic] = 0

    def write(self, topic: str, cdr: bytes, log_time_ns: int | None = None,
              publish_time_ns: int | None = None) -> None:
        """One serialized message on a declared topic (times: ns since the Unix epoch)."""
        if self._closed:
            return
        now = time.time_ns() if log_time_ns is None else int(log_time_ns)
        self._writer.add_message(channel_id=self._channels[topic], log_time=now,
                                 publish_time=now if publish_time_ns is None
                                 else int(publish_time_ns),
                                 data=cdr, sequence=self._seq[topic])
        self._seq[topic] += 1
        self.count += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()
