"""``bellshadow replay BAG CONFIG``: a recorded rosbag2 bag fed back through bell_test, shadow
and the recorder.

The replay node (``replay``, in this process) publishes the bag's inputs of those nodes (the
sim clock, the ephemerides, the link geometry, the stations and every link's counts windows),
as the bytes were recorded, in log-time order, paced at ``time.time_scale`` sim seconds per wall
second; its outputs (Bell tests, shadows, diagnostics, markers) are left out, so the nodes
make them anew. The nodes run in their own processes, told that ``replay`` is the source of
the streams (``sources.*``); bell_test has no randomness, so the replayed windows give the
recorded verdicts, test by test: the replay compares them (each recorded test whose windows are
all in the bag) and prints ``replayed N tests, M equal to the recorded`` and any difference.

The bag is read through once before any node starts: a damaged bag (no directory, no or a
broken ``metadata.yaml``, a truncated or corrupted MCAP) is refused with one line naming it and
what is wrong (ValueError; ``bellshadow replay`` exits with code 2). The replay's recorder never
writes into the bag it replays: when the config's ``recorder.bag_path`` exists already (the
config that recorded it), the replay is recorded to ``<bag_path>.replay`` (``.replay2``, ...),
and likewise an existing ``recorder.rrd_path`` to ``<stem>.replay.rrd``: a replay never
overwrites the recording or its run summary.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time

from .core.config import load_config
from .core.procs import stop_processes
from .launcher import node_command, node_env
from .nodes.common.bag_read import (
    BagContents,
    compare,
    get_message,
    is_batch,
    is_bell,
    is_counts,
    one_line,
    verdict_of,
)
from .nodes.common.names import batch_kind

#: Nodes a replay runs by default; the replay node's name (their streams' source).
REPLAY_NODES = ("bell_test", "shadow", "rerun_recorder")
REPLAY_NAME = "replay"
#: Topics fed back (relative to the namespace; per-link counts by pattern), and what is not.
INPUTS = ("/clock", "constellation/ephemeris", "links/geometry", "ground_stations")
_COUNTS = re.compile(r"^links/[A-Za-z0-9_]+/counts(_batch)?$")


#: Wall seconds a topic's first message waits for a reader (its node must have planned it:
#: bell_test holds the replay's first messages until it can name their publisher, up to 5 s).
READER_WAIT_S = 15.0
READER_SETTLE_S = 0.3
#: Who reads each replayed state topic (of the nodes a replay starts): the replay begins once
#: each of them subscribes. bell_test plans its links from the ephemerides and stations; a
#: first ephemeris heard only by the recorder would leave bell_test without links while the
#: replay waits for it on the first windows.
STATE_READERS = {"constellation/ephemeris": ("bell_test", "shadow", "rerun_recorder"),
                 "links/geometry": ("rerun_recorder",),
                 "ground_stations": ("bell_test", "shadow", "rerun_recorder")}


def _relative(topic: str, namespace: str) -> str | None:
    prefix = namespace.rstrip("/") + "/"
    return topic[len(prefix):] if topic.startswith(prefix) else None


def replayed_topics(topics, namespace: str = "/") -> list[str]:
    """The topics of a bag a replay publishes (fully qualified), in the order given."""
    out = []
    for t in topics:
        rel = _relative(t, namespace)
        if t == "/clock" or (rel is not None and (rel in INPUTS or _COUNTS.match(rel)
                                                  or batch_kind(rel) == "counts")):
            out.append(t)
    return out


def _recorder_bag(cfg) -> str | None:
    """Where the replay's recorder writes its bag: the config's ``recorder.bag_path``, or when
    that exists already, the first of ``<bag_path>.replay``, ``.replay2``, ... that does not
    (None without a bag_path)."""
    path = cfg["recorder"]["bag_path"]
    if not path or not os.path.exists(path):
        return None
    path = os.path.abspath(path)
    k = 1
    while os.path.exists(f"{path}.replay{k if k > 1 else ''}"):
        k += 1
    return f"{path}.replay{k if k > 1 else ''}"


def _recorder_rrd(cfg) -> str | None:
    """Where the replay's recorder writes its .rrd (and so its run summary): the config's
    ``recorder.rrd_path``, or when that exists already (the recording's own), the first of
    ``<stem>.replay.rrd``, ``<stem>.replay2.rrd``, ... that does not (None: keep the config's)."""
    path = cfg["recorder"]["rrd_path"]
    if not path or not os.path.exists(path):
        return None
    stem = os.path.splitext(os.path.abspath(path))[0]
    k = 1
    while os.path.exists(f"{stem}.replay{k if k > 1 else ''}.rrd"):
        k += 1
    return f"{stem}.replay{k if k > 1 else ''}.rrd"


def _pump(name, stream, out):
    for line in stream:
        out.write(f"[{name}] {line}" if line.endswith("\n") else f"[{name}] {line}\n")
        out.flush()


def replay(bag_path: str, config_path: str, nodes=REPLAY_NODES, time_scale: float | None = None,
           out=None) -> int:
    """Replay ``bag_path`` through ``nodes`` configured by ``config_path``; the exit code."""
    import rclpy
    from rclpy.node import Node
    from rosbags.rosbag2 import Reader

    from .nodes import common
    out = out or sys.stdout
    cfg = load_config(config_path)
    scale = float(time_scale or cfg["time"]["time_scale"])
    contents = BagContents(bag_path)
    reader = Reader(bag_path)
    try:
        reader.open()
    except Exception as e:  # noqa: BLE001 - it changed since it was read
        raise ValueError(f"{bag_path}: damaged bag: {one_line(e)}") from None
    try:
        conns = [c for c in reader.connections if c.topic in set(replayed_topics(
            [c.topic for c in reader.connections]))]
        if not any(is_counts(c.topic) for c in conns):
            raise ValueError(f"{bag_path}: no links/<id>/counts windows to replay")
        extra = {f"sources.{role}": REPLAY_NAME
                 for role in ("ephemeris", "link_emulator", "coincidence")}
        recorder_extra = {}
        own_bag = _recorder_bag(cfg)
        if own_bag is not None and "rerun_recorder" in nodes:
            recorder_extra["recorder.bag_path"] = own_bag
            out.write(f"[replay] {cfg['recorder']['bag_path']} exists already: the replay is "
                      f"recorded to {own_bag}\n")
        own_rrd = _recorder_rrd(cfg)
        if own_rrd is not None and "rerun_recorder" in nodes:
            recorder_extra["recorder.rrd_path"] = own_rrd
            out.write(f"[replay] {cfg['recorder']['rrd_path']} exists already: the replay's "
                      f"recording (and run summary) go to {own_rrd}\n")
        env = node_env()
        procs, pumps = {}, []
        for name in nodes:
            params = dict(extra) if name != "rerun_recorder" else recorder_extra
            procs[name] = subprocess.Popen(
                node_command(name, config_path, params), stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, text=True, bufsize=1, env=env,
                start_new_session=True)
            pumps.append(threading.Thread(target=_pump, args=(name, procs[name].stdout, out),
                                          daemon=True))
            pumps[-1].start()
            out.write(f"[replay] started {name} (pid {procs[name].pid})\n")
        stopped = []
        old = {s: signal.signal(s, lambda *_: stopped.append(1))
               for s in (signal.SIGINT, signal.SIGTERM)}
        rclpy.init()
        node = Node(REPLAY_NAME)
        verdicts = _Verdicts([t for t in contents.topics if is_bell(t)], common)
        expected = contents.replayable() if "bell_test" in procs else {}
        try:
            code = _publish(node, reader, conns, scale, common, out, stopped,
                            [p for p in procs.values()], started=tuple(procs),
                            done=lambda: set(expected) <= set(verdicts.tests),
                            progress=lambda: len(verdicts.tests))
            verdicts.stop()
            if "bell_test" in procs and not stopped and not code:
                result, lines = compare(expected, verdicts.tests)
                for line in lines:
                    out.write(f"[replay] {line}\n")
                code = code or result
        finally:
            verdicts.stop()
            node.destroy_node()
            rclpy.try_shutdown()
            stop_processes(procs, timeout_s=STOP_TIMEOUT_S)
            for t in pumps:
                t.join(timeout=5)
            for s, h in old.items():
                signal.signal(s, h)
        codes = {n: p.returncode for n, p in procs.items()}
        out.write(f"[replay] stopped: {', '.join(f'{n} exit code {c}' for n, c in codes.items())}"
                  "\n")
        return code or next((c for c in codes.values() if c not in (0, None)), 0)
    finally:
        reader.close()


class _Verdicts:
    """The replayed Bell tests (per-link topics ``topics``, and the batched data plane's
    BellTestArray topics), taken by a node and executor of their own in a thread, so a busy
    publishing loop never holds bell_test back; read with bell_test's history
    (``VERDICTS``), so a test published before the match is not missed."""

    def __init__(self, topics, common):
        import threading

        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from bellshadow_msgs.msg import BellTest, BellTestArray
        self.tests: dict[tuple, tuple] = {}
        self._node = Node(f"{REPLAY_NAME}_verdicts")
        for t in topics:
            if is_batch(t):
                self._node.create_subscription(
                    BellTestArray, t, lambda m: [self._on_test(x) for x in m.tests],
                    common.VERDICTS)
            else:
                self._node.create_subscription(BellTest, t, self._on_test, common.VERDICTS)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self._node)
        self._stopping = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_test(self, t) -> None:
        self.tests.setdefault((t.link_id, int(t.first_window_index), int(t.last_window_index)),
                              verdict_of(t))

    def _spin(self) -> None:
        while not self._stopping:
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - the context is going away
                return

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stopping = True
        self._thread.join(timeout=2.0)
        self._thread = None
        self._executor.shutdown(timeout_sec=0.5)
        self._node.destroy_node()


def _consumer_reads(node, topic: str) -> bool:
    """Whether the node that uses ``topic`` (bell_test for counts windows; any reader for the
    rest) subscribes to it: a recorder alone must not start a link's windows."""
    infos = node.get_subscriptions_info_by_topic(topic)
    if not is_counts(topic):
        return bool(infos)
    # a reader whose node the graph cannot name yet may be bell_test
    from .nodes.common.sources import UNKNOWN
    return any(i.node_name in ("bell_test", UNKNOWN) for i in infos)


def _expects_reader(node, topic: str, started) -> bool:
    """Whether a node of this replay (``started``) reads ``topic``: its first message then waits
    for that reader; a topic none of them reads (links/geometry without the recorder) does not."""
    if is_counts(topic):
        return "bell_test" in started
    rel = _relative(topic, node.get_namespace())
    return rel not in STATE_READERS or bool(_state_readers_of(rel, started))


def _state_readers_of(rel: str, started) -> set:
    """The nodes of this replay (``started``) that read state topic ``rel``."""
    return set(STATE_READERS.get(rel, ())) & set(started)


def _qos_of(topic: str, common):
    if is_counts(topic):
        return common.STREAM
    if topic == "/clock":
        return common.CLOCK
    if topic.endswith("ground_stations"):
        return common.LATCHED
    return common.RELIABLE


def _state_readers_ready(node, pubs, started) -> bool:
    """Every started node that reads a state topic subscribes to it, and the publisher has
    matched every reader the graph shows (:data:`STATE_READERS`)."""
    ns = node.get_namespace()
    for topic, pub in pubs.items():
        if topic == "/clock" or is_counts(topic):
            continue
        rel = _relative(topic, ns)
        want = _state_readers_of(rel, started)
        if not want:            # no node of this replay reads it (links/geometry: the recorder)
            continue
        infos = node.get_subscriptions_info_by_topic(topic)
        names = {i.node_name for i in infos}
        if not infos or not want <= names or pub.get_subscription_count() < len(infos):
            return False
    return True


#: After the last message, the nodes have at least FINISH_S wall seconds to make their last tests
#: and shadows; then the replay waits for every recorded test to come back while they keep
#: coming (a busy bell_test works through its queue: FINISH_IDLE_S without a new one ends the
#: wait), at most FINISH_MAX_S.
FINISH_S = 3.0
FINISH_IDLE_S = 15.0
FINISH_MAX_S = 600.0
#: Wall seconds the replay's nodes have to stop (SIGINT) before SIGTERM: the recorder finishes
#: its bag, then compacts its .rrd, which takes seconds on a loaded machine.
STOP_TIMEOUT_S = 15.0


def _publish(node, reader, conns, scale, common, out, stopped, procs, started=(),
             done=lambda: True, progress=lambda: 0) -> int:
    import rclpy

    pubs = {}
    for c in conns:
        pubs[c.topic] = node.create_publisher(get_message(c.msgtype), c.topic,
                                              _qos_of(c.topic, common))
    # the nodes subscribe to the state topics at start: wait for those that read each (bounded)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not _state_readers_ready(node, pubs, started):
        rclpy.spin_once(node, timeout_sec=0.05)
        if any(p.poll() is not None for p in procs):
            out.write("[replay] a node stopped before the replay began\n")
            return 1
    waited = set()
    first_log = last_log = None
    wall0 = time.monotonic()
    n = 0
    for conn, log_ns, raw in reader.messages(connections=conns):
        if stopped:
            break
        if first_log is None:
            first_log = log_ns
        last_log = log_ns
        due = wall0 + (log_ns - first_log) / 1e9 / scale
        while time.monotonic() < due:
            rclpy.spin_once(node, timeout_sec=min(0.01, max(due - time.monotonic(), 0)))
        pub = pubs[conn.topic]
        if conn.topic not in waited:         # its first message: wait for its consumer
            waited.add(conn.topic)
            until = time.monotonic() + (READER_WAIT_S if _expects_reader(
                node, conn.topic, started) else 0.0)
            while time.monotonic() < until and not (
                    _consumer_reads(node, conn.topic) and pub.get_subscription_count()
                    >= len(node.get_subscriptions_info_by_topic(conn.topic))):
                rclpy.spin_once(node, timeout_sec=0.02)
            settle = time.monotonic() + READER_SETTLE_S    # the match, both ways
            while time.monotonic() < settle:
                rclpy.spin_once(node, timeout_sec=0.02)
            wall0 += time.monotonic() - due if time.monotonic() > due else 0.0
        pub.publish(bytes(raw))
        n += 1
    # let the nodes finish what they were given (their last tests and shadows)
    t0 = last = time.monotonic()
    seen = progress()
    while not stopped and time.monotonic() < t0 + FINISH_MAX_S and (
            time.monotonic() < t0 + FINISH_S or not done()):
        rclpy.spin_once(node, timeout_sec=0.05)
        if progress() != seen:
            seen, last = progress(), time.monotonic()
        elif time.monotonic() > max(last, t0 + FINISH_S) + FINISH_IDLE_S:
            break
    span = (last_log - first_log) / 1e9 if first_log is not None else 0.0
    out.write(f"[replay] published {n} messages on {len(pubs)} topics, {span:g} sim s of the "
              f"bag at time scale {scale:g}\n")
    return 0
