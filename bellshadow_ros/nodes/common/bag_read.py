"""Reading a recorded bag for a replay (:mod:`bellshadow_ros.replay`): which topics hold
windows and tests, what a replay must reproduce of a test, and :class:`BagContents` (a bag
read through once, so a damaged one is refused before a node starts).

Window topics: a link's ``links/<id>/counts`` (or ``counts_batch``), and the batched data
plane's ``batches/counts`` (``batches/shard<k>of<N>/counts``: LinkCountsBatch, many links a
message); tests: ``links/<id>/bell`` (BellTest) and ``batches/bell`` (BellTestArray).
"""

from __future__ import annotations

import math
import os

from .names import batch_kind


def is_counts(topic: str) -> bool:
    """A link's counts windows: one a message, a batch of them (click batches), or many
    links' batches (the batched data plane)."""
    return topic.endswith("/counts") or topic.endswith("/counts_batch")


def one_line(e: BaseException) -> str:
    """An exception as one line: its type and message."""
    return " ".join(f"{type(e).__name__}: {e}".split())


def is_bell(topic: str) -> bool:
    """A topic of Bell tests: a link's (BellTest) or the batched data plane's (BellTestArray)."""
    return topic.startswith("/") and topic.rsplit("/", 1)[-1] == "bell" and (
        "/links/" in topic or batch_kind(topic) == "bell")


def is_batch(topic: str) -> bool:
    """A topic of the batched data plane (many links a message)."""
    return batch_kind(topic) is not None


def verdict_of(t) -> tuple:
    """What a replay must reproduce of a BellTest: S mean and sigma, passed, runs, undefined
    runs, S per run."""
    return (float(t.s_mean), float(t.s_sigma), bool(t.passed), int(t.n_runs),
            int(t.n_undefined_runs), tuple(float(x) for x in t.s_per_run))


def same_verdict(a: tuple, b: tuple) -> bool:
    """Equal verdicts (an undefined run's S is NaN in both)."""
    def eq(x, y):
        return x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
    return a[2:5] == b[2:5] and eq(a[0], b[0]) and eq(a[1], b[1]) and len(a[5]) == len(b[5]) \
        and all(eq(x, y) for x, y in zip(a[5], b[5]))


class BagContents:
    """What a replay needs of a bag, read through once (so a damaged one is refused before a
    node starts): its connections, per link the windows it holds, and the recorded Bell tests
    by (link, first window, last window)."""

    def __init__(self, bag_path: str):
        from rclpy.serialization import deserialize_message
        from rosbags.rosbag2 import Reader
        self.path = bag_path
        if not os.path.isdir(bag_path):
            raise ValueError(f"{bag_path}: no such bag (not a directory)")
        if not os.path.isfile(os.path.join(bag_path, "metadata.yaml")):
            raise ValueError(f"{bag_path}: not a rosbag2 bag (no metadata.yaml)")
        self.windows: dict[str, set] = {}      # link id -> window indices in the bag
        self.tests: dict[tuple, tuple] = {}    # (link, first, last) -> verdict_of
        self.n_messages = 0
        try:
            reader = Reader(bag_path)
            reader.open()
        except Exception as e:  # noqa: BLE001 - rosbags raises many kinds for a damaged bag
            raise ValueError(f"{bag_path}: damaged bag, cannot be opened: {one_line(e)}") \
                from None
        try:
            self.topics = [c.topic for c in reader.connections]
            types = {}
            for c in reader.connections:
                if is_counts(c.topic) or is_bell(c.topic):
                    types[c.id] = get_message(c.msgtype)
            for conn, _, raw in reader.messages():
                self.n_messages += 1
                cls = types.get(conn.id)
                if cls is None:
                    continue
                msg = deserialize_message(bytes(raw), cls)
                batch = is_batch(conn.topic)
                if is_bell(conn.topic):
                    for t in (msg.tests if batch else [msg]):
                        self.tests.setdefault((t.link_id, int(t.first_window_index),
                                               int(t.last_window_index)), verdict_of(t))
                    continue
                for w in (msg.batches if batch else [msg]):
                    idx = w.window_index
                    self.windows.setdefault(w.link_id, set()).update(
                        [int(idx)] if isinstance(idx, int) else (int(i) for i in idx))
        except Exception as e:  # noqa: BLE001 - a truncated or corrupted MCAP, bad CDR
            raise ValueError(f"{bag_path}: damaged bag, unreadable after {self.n_messages} "
                             f"messages: {one_line(e)}") from None
        finally:
            try:
                reader.close()
            except Exception:  # noqa: BLE001 - it was refused already
                pass

    def replayable(self) -> dict:
        """The recorded tests whose windows all are in the bag (the others began before it)."""
        return {k: v for k, v in self.tests.items()
                if all(i in self.windows.get(k[0], ()) for i in range(k[1], k[2] + 1))}


def compare(recorded: dict, replayed: dict) -> tuple[int, list[str]]:
    """``(exit code, lines)``: ``replayed N tests, M equal to the recorded`` and a line per
    difference (a test that differs, a recorded test not replayed); 1 when any."""
    both = sorted(set(recorded) & set(replayed))
    differ = [k for k in both if not same_verdict(recorded[k], replayed[k])]
    missing = sorted(set(recorded) - set(replayed))
    lines = [f"replayed {len(both)} tests, {len(both) - len(differ)} equal to the recorded"]
    for lid, a, b in differ[:20]:
        r, p = recorded[(lid, a, b)], replayed[(lid, a, b)]
        lines.append(f"  {lid} windows {a}-{b}: recorded S {r[0]:.6f} +- {r[1]:.6f} "
                     f"passed {r[2]}, replayed S {p[0]:.6f} +- {p[1]:.6f} passed {p[2]}")
    if len(differ) > 20:
        lines.append(f"  ... and {len(differ) - 20} more that differ")
    if missing:
        lines.append(f"  {len(missing)} recorded tests (their windows all in the bag) were not "
                     "replayed: " + ", ".join(f"{lid} {a}-{b}" for lid, a, b in missing[:10])
                     + (" ..." if len(missing) > 10 else ""))
    return (1 if differ or missing else 0), lines


def get_message(type_name: str):
    """The message class of a ROS type name (``bellshadow_msgs/msg/Ephemeris``)."""
    import importlib
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
