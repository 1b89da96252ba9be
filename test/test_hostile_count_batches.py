"""The batched data plane (``link_emulator.data_plane: batched``, the default) gets hostile
count batches on ``batches/counts``.

ephemeris, link_emulator and bell_test run in their own processes over a pass of one satellite
above New York City; this process reads the verdicts on ``stations/nyc/bell``. A node of this
process publishes a forged LinkCountsBatch (it is no stream's source: the topic is refused
while it publishes, and no verdict is made of its windows), or takes the link emulator's name
(its batches reach bell_test's checks): each bad batch is refused whole, with a log line
naming the field, no node dies, and the verdicts go on. The per-link topics' hostile inputs:
test_hostile_inputs.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from linkgraph import write_config
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_msgs.msg import BellTest, LinkCountsBatch
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.schedule import schedule_from_config
from bellshadow_ros.core.physics.bell import Settings, bell_test
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import time_msg, time_ns
from bellshadow_ros.nodes.common.windows import counts_batch_msg

NYC = "ring_00__nyc"
NODES = ("link_emulator", "bell_test")
#: A perfect source's settings and table (S 2.83 in every run).
PERFECT = Settings(angles_a_deg=(0.0, 45.0), angles_b_deg=(0.0, 45.0, -22.5, 22.5),
                   chsh_a=(0, 1), chsh_b=(2, 3), key_a=(0, 1), key_b=(0, 1))


def perfect_table() -> np.ndarray:
    table = np.zeros((2, 4, 2, 2), int)
    for i, a in enumerate(PERFECT.angles_a_deg):
        for j, b in enumerate(PERFECT.angles_b_deg):
            same = round(50 * (1 - math.cos(math.radians(2 * (a - b)))))
            table[i, j] = [[same // 2, (100 - same) // 2], [(100 - same) // 2, same // 2]]
    return table


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    path = write_config(
        tmp_path_factory.mktemp("hostile_batches"),
        time={"start_utc": "2026-06-21T00:02:00Z", "time_scale": 15.0},
        link_emulator={"test_period_s": 10.0, "data_plane": "batched"},
        launch={"nodes": ["ephemeris", *NODES]})
    procs = {n: NodeProcess(n, path) for n in NODES}
    node = start_probe("hostile_count_batches_probe")
    g = Graph(node, path, procs)
    try:
        for p in procs.values():
            assert p.wait_for_output("t_acq", 30.0), p.output()
        procs["ephemeris"] = NodeProcess("ephemeris", path)
        assert spin_until(node, lambda: g.tests.msgs, 90.0), \
            {n: p.output()[-2000:] for n, p in procs.items()}
        yield g
    finally:
        g.impostor.destroy_node()
        stop_probe(node)
        for p in procs.values():
            p.stop()


class Graph:
    def __init__(self, node, path, procs):
        self.node, self.procs = node, procs
        self.cfg = load_config(path)
        self.schedule = schedule_from_config(self.cfg)
        self.topic = common.topic_batches("counts", self.cfg["shard"])
        self.tests = Inbox(node, BellTest, common.topic_station_bell("nyc"), common.VERDICTS)
        self.clock = Inbox(node, Clock, common.TOPIC_CLOCK, common.CLOCK)
        self.impostor = Node("link_emulator")     # the batches' source's name, in this process
        self._impostor_pub = None

    def impostor_pub(self):
        if self._impostor_pub is None:
            self._impostor_pub = self.impostor.create_publisher(LinkCountsBatch, self.topic,
                                                                common.STREAM)
            spin_until(self.node, lambda: self._impostor_pub.get_subscription_count() > 0, 10.0)
        return self._impostor_pub

    def next_block(self) -> tuple[int, int]:
        """The first window index of the next test block and the sequence after NYC's last."""
        spin_until(self.node, lambda: self.clock.msgs, 10.0)
        period = self.schedule.period_windows
        k = self.schedule.index_of(time_ns(self.clock.msgs[-1].clock)) + period
        return k - k % period, max(t.last_sequence for t in self.tests.msgs) + 1

    def batch(self, k0: int, seq0: int, n: int, **change) -> LinkCountsBatch:
        """A well-formed LinkCountsBatch of NYC's windows k0.. (a perfect source's tables),
        with ``change`` set on its one CoincidenceCountsBatch."""
        rows = [(self.schedule.start_ns(k0 + i), self.schedule.end_ns(k0 + i), k0 + i,
                 seq0 + i, perfect_table(), 100, 100, 0.0) for i in range(n)]
        sub = counts_batch_msg(NYC, "single_downlink", "count", PERFECT, rows, 1e-9)
        for name, value in change.items():
            setattr(sub, name, value)
        m = LinkCountsBatch(batches=[sub])
        m.header.stamp = time_msg(self.schedule.end_ns(k0 + n - 1))
        return m

    def expect_refusal(self, send, phrase):
        p = self.procs["bell_test"]
        before = p.output().count("refused")
        send()
        ok = spin_until(self.node, lambda: p.output().count("refused") > before
                        and phrase in p.output().split("refused", before + 1)[-1], 30.0)
        assert ok, f"{phrase!r} not refused by bell_test:\n{p.output()[-2000:]}"
        assert all(q.alive() for q in self.procs.values())

    def verdicts_continue(self, n=2, timeout_s=60.0):
        have = len(self.tests.msgs)
        assert spin_until(self.node, lambda: len(self.tests.msgs) >= have + n, timeout_s), \
            {k: p.output()[-1500:] for k, p in self.procs.items()}


def test_a_forged_batch_of_another_node_never_reaches_a_verdict(graph):
    g = graph
    n_runs = g.cfg["bell"]["n_runs"]
    k0, seq0 = g.next_block()
    forged = g.batch(k0, seq0, n_runs)
    would = bell_test(np.stack([perfect_table()] * n_runs), PERFECT, g.cfg["bell"]["n_sigma"])
    assert would.passed and would.s_mean > 2.8 and would.s_sigma < 1e-9    # it would pass
    pub = g.node.create_publisher(LinkCountsBatch, g.topic, common.STREAM)
    try:
        spin_until(g.node, lambda: pub.get_subscription_count() > 0, 10.0)
        g.expect_refusal(lambda: pub.publish(forged),
                         "/hostile_count_batches_probe also publish(es) here")
    finally:
        g.node.destroy_publisher(pub)
    g.verdicts_continue(n=3)               # the emulator's stream goes on after it
    got = [(t.first_window_index, t.s_mean, t.s_sigma) for t in g.tests.msgs]
    assert not [x for x in got if x[2] < 1e-9 and abs(x[1] - would.s_mean) < 1e-9], got


@pytest.mark.parametrize("field, value, phrase", [
    ("counts", [1] * 15, "counts has 15"),
    ("sequence", [5], "sequence has 1 entries"),
    ("link_id", "ring_00__nyc/../x", "not planned here"),
])
def test_a_bad_batch_from_the_sources_name_is_refused_naming_the_field(graph, field, value,
                                                                       phrase):
    import array
    g = graph
    k0, seq0 = g.next_block()
    if field == "counts":
        value = array.array("I", value)
    elif field == "sequence":
        value = array.array("Q", value)
    bad = g.batch(k0, seq0, 3, **{field: value})
    g.expect_refusal(lambda: g.impostor_pub().publish(bad), phrase)
    g.verdicts_continue()
