"""Two hosts, one graph: two network namespaces joined by a veth pair (198.18.0.0/15, created
here), DDS over UDP between them with discovery opted in (SUBNET). Host A runs the ephemeris
and link_emulator shard 1/2; host B runs shard 2/2, bell_test and the recorder. Every test
that host B's bell_test publishes equals the single-host run's (same config, same seed).

The test machine runs as root; if the namespaces cannot be made the test fails with the
reason (it is never skipped). The namespaces: test/netns.py."""

from __future__ import annotations

import json
import math
import time

import pytest
from netns import NetnsError, TwoHosts
from rosproc import Inbox, LaunchRun, spin_until, stop_group, write_graph_config
from test_shards import LINKS, config

from bellshadow_msgs.msg import BellTest
from bellshadow_ros.nodes import common

#: The collector host B runs: every per-link BellTest as a JSON line.
COLLECTOR = r"""
import json, sys, time
import rclpy
from rclpy.node import Node
from bellshadow_msgs.msg import BellTest
from bellshadow_ros.nodes import common
rclpy.init()
node = Node("multi_host_collector")
out = open(sys.argv[1], "w")
def keep(m):
    out.write(json.dumps({"link_id": m.link_id, "first": m.first_window_index,
                          "last": m.last_window_index, "s_mean": m.s_mean,
                          "s_sigma": m.s_sigma, "passed": m.passed}) + "\n")
    out.flush()
subs = [node.create_subscription(BellTest, common.topic_bell(lid), keep, common.STREAM)
        for lid in sys.argv[3:]]
deadline = time.monotonic() + float(sys.argv[2])
while rclpy.ok() and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
"""


@pytest.fixture
def two_hosts():
    try:
        hosts = TwoHosts()
    except NetnsError as e:
        pytest.fail(f"cannot set up the test network: {e}")
    try:
        yield hosts
    finally:
        hosts.delete()


def test_two_hosts_over_a_veth_pair_give_the_single_host_verdicts(tmp_path, probe, two_hosts):
    net = two_hosts
    nodes = ["ephemeris", "link_emulator", "bell_test", "rerun_recorder"]
    cfg = config(launch={"nodes": nodes},
                 recorder={"mode": "save", "rrd_path": str(tmp_path / "b.rrd")})
    path = write_graph_config(tmp_path, cfg)

    # the single-host run, on this host's loopback (the test session's domain): its own
    # launch.nodes, or its ephemeris would wait (time.start_wait_s) for a recorder never started
    single = {lid: Inbox(probe, BellTest, f"/single/{common.topic_bell(lid)}", common.STREAM)
              for lid in LINKS}
    (tmp_path / "single").mkdir()
    ref = LaunchRun(write_graph_config(tmp_path / "single", config()), "--namespace", "single")

    py = ["-m", "bellshadow_ros.cli", "launch", path]
    procs, logs = [], []
    collected = tmp_path / "b_tests.jsonl"
    try:
        # host B first (its nodes wait for the clock from A), then host A
        for host, args, name in (
                ("b", ["-c", COLLECTOR, str(collected), "150", *LINKS], "collector"),
                ("b", py + ["--nodes", "bell_test,rerun_recorder"], "b_whole"),
                ("b", py + ["--nodes", "link_emulator", "--shard", "2/2"], "b_shard"),
                ("a", py + ["--nodes", "ephemeris,link_emulator", "--shard", "1/2"], "a")):
            p, log = net.popen(host, args, tmp_path / f"{name}.log")
            procs.append(p)
            logs.append(log)
        host_a = procs[-1]
        assert spin_until(probe, lambda: host_a.poll() is not None and ref.proc.poll()
                          is not None, 150), "the runs did not end in 150 s"
        time.sleep(1.0)   # the last tests on their way from B's bell_test to the collector
        rx = net.rx_bytes("b")
    finally:
        for p in procs:
            stop_group(p)
        for log in logs:
            log.close()
        ref.finish()
    text = {n: (tmp_path / f"{n}.log").read_text() for n in ("a", "b_whole", "b_shard")}
    assert host_a.returncode == 0, text["a"][-3000:]
    assert "sim start" in text["a"] and "[ephemeris]" in text["a"], text["a"][-3000:]
    # host A's ephemeris saw host B's nodes before it started the clock
    assert "bell_test" in text["a"] and "without them" not in text["a"], text["a"][-3000:]
    assert "sim start" in ref.text() and "without them" not in ref.text(), ref.text()[-3000:]
    assert "Recording" in text["b_whole"] or (tmp_path / "b.rrd").exists(), text["b_whole"][-2000:]

    # the graph's traffic went over the veth pair: A's clock, geometry and shard 1's windows
    assert int(rx or 0) > 200_000, rx

    got = {}
    for line in collected.read_text().splitlines():
        m = json.loads(line)
        got[(m["link_id"], m["first"], m["last"])] = m
    assert got, "host B's bell_test published no test: " + text["b_whole"][-3000:]
    want = {(lid, m.first_window_index, m.last_window_index): m
            for lid, inbox in single.items() for m in inbox.msgs}
    common_keys = sorted(set(got) & set(want))
    for key in common_keys:
        a, b = want[key], got[key]
        assert a.passed == b["passed"], key
        for f in ("s_mean", "s_sigma"):
            x, y = getattr(a, f), b[f]
            assert x == y or (math.isnan(x) and math.isnan(y)), (key, f, x, y)
    by_link = {lid: [k for k in common_keys if k[0] == lid] for lid in LINKS}
    # both shards' links reach host B's verdicts: ring_00's from host A, ring_01's from B
    print(f"multi-host: {len(common_keys)} tests equal to the single-host run's; host B's "
          f"veth received {int(rx) / 1e6:.1f} MB")
    assert len(by_link["ring_00__nyc"]) >= 10 and len(by_link["ring_01__antipode"]) >= 10, \
        {lid: len(k) for lid, k in by_link.items()}
