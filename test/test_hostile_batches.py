"""A batched click graph (``link_emulator.click_batch_windows`` = 20) gets hostile batches.

ephemeris, link_emulator, coincidence and bell_test run in their own processes over a pass of
one satellite above New York City at click level. A node of this process takes the link
emulator's name (its DetectorClicksBatch reaches coincidence's content checks) or the
coincidence node's (its CoincidenceCountsBatch reaches bell_test's): each bad batch is refused
with a log line naming the field, counted in /diagnostics, no node dies, and verdicts go on.
"""

from __future__ import annotations

import array

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from linkgraph import LINK, write_config
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from rosproc import Inbox, NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_msgs.msg import BellTest, CoincidenceCountsBatch, DetectorClicksBatch
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.schedule import schedule_from_config
from bellshadow_ros.core.physics.bell import Settings
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import time_ns
from bellshadow_ros.nodes.common.windows import clicks_batch_msg, counts_batch_msg

NODES = ("link_emulator", "coincidence", "bell_test")
N = 20


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    path = write_config(
        tmp_path_factory.mktemp("hostile_batches"),
        time={"start_utc": "2026-06-21T00:02:00Z", "time_scale": 15.0},
        link_emulator={"test_period_s": 10.0, "click_links": [LINK], "click_batch_windows": N})
    procs = {n: NodeProcess(n, path) for n in NODES}
    node = start_probe("hostile_batches_probe")
    impostors = {n: Node(n) for n in ("link_emulator", "coincidence")}
    g = {"node": node, "procs": procs, "impostors": impostors, "pubs": {},
         "schedule": schedule_from_config(load_config(path)),
         "tests": Inbox(node, BellTest, common.topic_bell(LINK), common.STREAM),
         "clock": Inbox(node, Clock, common.TOPIC_CLOCK, common.CLOCK),
         "diags": Inbox(node, DiagnosticArray, common.TOPIC_DIAGNOSTICS, common.DIAGNOSTICS)}
    try:
        for p in procs.values():
            assert p.wait_for_output("t_acq", 30.0), p.output()
        procs["ephemeris"] = NodeProcess("ephemeris", path)
        assert spin_until(node, lambda: g["tests"].msgs, 90.0), \
            {n: p.output()[-2000:] for n, p in procs.items()}
        yield g
    finally:
        for n in impostors.values():
            n.destroy_node()
        stop_probe(node)
        for p in procs.values():
            p.stop()


def publisher(g, msg_type, topic, as_node):
    if topic not in g["pubs"]:
        pub = g["impostors"][as_node].create_publisher(msg_type, topic, common.STREAM)
        g["pubs"][topic] = pub
        assert spin_until(g["node"], lambda: pub.get_subscription_count() > 0, 10.0)
    return g["pubs"][topic]


def next_windows(g, n):
    spin_until(g["node"], lambda: g["clock"].msgs, 10.0)
    k0 = g["schedule"].index_of(time_ns(g["clock"].msgs[-1].clock)) - 200
    return list(range(k0, k0 + n))


def clicks_batch(g, n=4):
    ks = next_windows(g, n)
    s = g["schedule"]
    clicks = [(np.array([10, 20], np.int64), np.array([0, 1], np.uint8),
               np.array([1, -1], np.int8))] * n
    return clicks_batch_msg(LINK, "b", "nyc", [s.start_ns(k) for k in ks],
                            [s.end_ns(k) for k in ks], ks, list(range(10**6, 10**6 + n)),
                            [0.0] * n, [0.0] * n, (0.0, 45.0, -22.5, 22.5), clicks)


def counts_batch(g, n=4):
    ks = next_windows(g, n)
    s = g["schedule"]
    st = Settings(angles_a_deg=(0.0, 45.0), angles_b_deg=(-22.5, 22.5), chsh_a=(0, 1),
                  chsh_b=(0, 1), key_a=(0, 1), key_b=(0, 1))
    rows = [(s.start_ns(k), s.end_ns(k), k, 10**6 + i, np.ones((2, 2, 2, 2), int), 5, 5, 0.0)
            for i, k in enumerate(ks)]
    return counts_batch_msg(LINK, "single_downlink", "click", st, rows, 1e-9)


def spoil_offsets(m):
    m.click_offsets = array.array("I", [0, 2, 1, 6, 8])


def spoil_windows(m):
    m.window_index = array.array("Q", [m.window_index[0], m.window_index[0] + 2,
                                       m.window_index[0] + 3, m.window_index[0] + 4])


def spoil_lengths(m):
    m.sequence = array.array("Q", list(m.sequence)[:2])


def spoil_tags(m):
    m.time_tags_ps = array.array("q", [10, 20, 10, 20, 30, 5, 10, 20])


def spoil_outcome(m):
    m.outcome = array.array("b", [1, 0, 1, -1, 1, -1, 1, -1])


CLICK_CASES = [("offsets", spoil_offsets, "click_offsets not monotone at entry 2"),
               ("windows", spoil_windows, "window_index not consecutive at entry 1"),
               ("lengths", spoil_lengths, "sequence has 2 entries"),
               ("tags", spoil_tags, "time_tags_ps not sorted in window entry 2"),
               ("outcome", spoil_outcome, "outcome must be +1 or -1")]


def expect_refusal(g, proc, send, phrase):
    p = g["procs"][proc]
    before = p.output().count("refused")
    send()
    ok = spin_until(g["node"], lambda: p.output().count("refused") > before
                    and phrase in p.output().split("refused", before + 1)[-1], 30.0)
    assert ok, f"{phrase!r} not refused by {proc}:\n{p.output()[-2000:]}"
    assert p.alive()


@pytest.mark.parametrize("name,spoil,phrase", CLICK_CASES, ids=[c[0] for c in CLICK_CASES])
def test_a_bad_clicks_batch_is_refused_naming_the_field(graph, name, spoil, phrase):
    m = clicks_batch(graph)
    spoil(m)
    pub = publisher(graph, DetectorClicksBatch, common.topic_clicks_batch(LINK, "b"),
                    "link_emulator")
    expect_refusal(graph, "coincidence", lambda: pub.publish(m), phrase)


def test_a_batch_of_more_windows_than_configured_is_refused(graph):
    m = clicks_batch(graph, n=N + 1)
    pub = publisher(graph, DetectorClicksBatch, common.topic_clicks_batch(LINK, "b"),
                    "link_emulator")
    expect_refusal(graph, "coincidence", lambda: pub.publish(m),
                   f"more than link_emulator.click_batch_windows={N}")


def test_a_bad_counts_batch_is_refused_naming_the_field(graph):
    pub = publisher(graph, CoincidenceCountsBatch, common.topic_counts_batch(LINK),
                    "coincidence")
    m = counts_batch(graph)
    m.counts = array.array("I", list(m.counts)[:-3])
    expect_refusal(graph, "bell_test", lambda: pub.publish(m), "counts has 61 entries")
    m = counts_batch(graph)
    m.singles_a = array.array("Q", [1])
    expect_refusal(graph, "bell_test", lambda: pub.publish(m), "singles_a has 1 entries")


def test_refusals_are_counted_in_diagnostics_and_verdicts_go_on(graph):
    g = graph
    have = len(g["tests"].msgs)
    assert spin_until(g["node"], lambda: len(g["tests"].msgs) >= have + 2, 60.0), \
        {k: p.output()[-1500:] for k, p in g["procs"].items()}
    for n, p in g["procs"].items():
        assert p.alive(), f"{n} died:\n{p.output()[-3000:]}"

    def refused(who, what):
        for msg in reversed(g["diags"].msgs):
            for st in msg.status:
                if st.name.split(":")[0] == who:
                    return int({kv.key: kv.value for kv in st.values}.get(f"refused_{what}", 0))
        return 0
    g["diags"].msgs.clear()
    assert spin_until(g["node"], lambda: refused("coincidence", "clicks") >= len(CLICK_CASES) + 1
                      and refused("bell_test", "counts") >= 2, 60.0), \
        (refused("coincidence", "clicks"), refused("bell_test", "counts"))
    assert not [t for t in g["tests"].msgs if t.first_sequence >= 10**6]   # none forged
