"""A latched stream whose message was refused during an intrusion is taken once it ends.

/ground_stations is latched (transient local, depth 1) and the ephemeris publishes it only when
the station list changes. While another node publishes there, the graph refuses the topic
(``nodes/common/sources.py``), the ephemeris's one message with it, and that message is never
sent again: a node started beside an intruder (or restarted while a killed participant still
lingered in the graph) would never plan a link. Here an intruder publishes on /ground_stations,
bell_test starts and refuses it, the ephemeris starts, and the intruder stays until bell_test
has refused the ephemeris's message too, and leaves: bell_test must then take the ephemeris's
stations and plan the link.
"""

from __future__ import annotations

import re

from linkgraph import write_config
from rosproc import NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_msgs.msg import GroundStationArray
from bellshadow_ros.nodes import common

LINK = "ring_00__nyc"
INTRUDER = "latched_intruder"


def refused_stations(text: str) -> int:
    """Messages on /ground_stations that bell_test refused because the intruder published there
    (a line of held messages refused counts each)."""
    n = 0
    for line in text.splitlines():
        if "refused stations" in line and f"/{INTRUDER} also publish" in line:
            held = re.search(r"\((\d+) held message", line)
            n += int(held.group(1)) if held else 1
    return n


def test_latched_stations_refused_while_an_intruder_published_are_taken_after_it(tmp_path):
    path = write_config(tmp_path, launch={"nodes": ["ephemeris", "bell_test"]})
    node = start_probe(INTRUDER)
    procs = {}
    try:
        pub = node.create_publisher(GroundStationArray, common.TOPIC_GROUND_STATIONS,
                                    common.LATCHED)
        pub.publish(GroundStationArray())
        procs["bell_test"] = bell = NodeProcess("bell_test", path)

        def planned() -> bool:
            return any(e.node_name == "bell_test"
                       for e in node.get_subscriptions_info_by_topic(common.topic_counts(LINK)))

        # bell_test knows the intruder before the ephemeris starts (which of two publishers
        # a new reader discovers first is a race): then the ephemeris's message is refused too
        assert spin_until(node, lambda: refused_stations(bell.output()) >= 1, 60.0), \
            bell.output()
        procs["ephemeris"] = NodeProcess("ephemeris", path)
        assert spin_until(node, lambda: refused_stations(bell.output()) >= 2, 60.0), \
            {n: p.output()[-2000:] for n, p in procs.items()}
        assert not planned(), bell.output()[-2000:]
        node.destroy_publisher(pub)
        # once only the ephemeris publishes there, its latched stations plan the link
        assert spin_until(node, planned, 30.0), bell.output()[-3000:]
        assert "subscribed anew" in bell.output()
        assert all(p.alive() for p in procs.values())
    finally:
        for p in procs.values():
            p.stop()
        stop_probe(node)
