"""The 100-satellite config (config/walker_100.yaml: a Walker shell of 100 satellites over the
paper's three US East Coast stations, 300 links) on the batched data plane, run three ways
side by side with the same seed: whole (one launch), as two shards on one host (two launches,
one domain), and as two shards on two hosts (two network namespaces joined by a veth pair,
198.18.0.0/15, made here; DDS over UDP between them). Every way gives the same Bell tests,
test by test: which windows form a test is the schedule's, and where a link is emulated and
tested changes nothing.

Each run's tests are taken from its batches/.../bell topics by a collector process (on host B
for the two hosts), written as JSON lines. The two shards' run is recorded too (shard 1's
rerun_recorder, with a bag): the bag holds both shards' windows, every window published is
recorded or counted as dropped. The test machine runs as root; if the namespaces
cannot be made the test fails with the reason."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys

import pytest
import yaml
from netns import NetnsError, TwoHosts
from rosproc import LaunchRun, stop_group, write_graph_config

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DURATION_S, TIME_SCALE = 150.0, 10.0

#: Every BellTest of the BellTestArrays on the topics argv[2:], as JSON lines in argv[1], until
#: SIGINT and then 1 s without a message.
COLLECTOR = r"""
import json, signal, sys, time
import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from bellshadow_msgs.msg import BellTestArray
from bellshadow_ros.nodes import common
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = Node("constellation_collector")
out = open(sys.argv[1], "w")
stop, last = [], [time.monotonic()]
signal.signal(signal.SIGINT, lambda *_: stop.append(time.monotonic()))
def keep(m):
    last[0] = time.monotonic()
    for t in m.tests:
        out.write(json.dumps([t.link_id, t.first_window_index, t.last_window_index,
                              t.first_sequence, t.last_sequence, t.n_runs, t.n_undefined_runs,
                              list(t.s_per_run), t.s_mean, t.s_sigma, t.passed, t.qber,
                              t.n_key, t.windows_lost, t.source, t.scenario]) + "\n")
subs = [node.create_subscription(BellTestArray, t, keep, common.VERDICTS) for t in sys.argv[2:]]
print("collecting", flush=True)
while not stop or time.monotonic() - max(stop[0], last[0]) < 1.0:
    rclpy.spin_once(node, timeout_sec=0.1)
out.close()
"""


def walker_100(tmp_path, bag=None) -> str:
    """The config; with ``bag``, its recorder records the graph there (a folder of its own)."""
    with open(os.path.join(REPO, "config", "walker_100.yaml"), encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    cfg["ground_stations_file"] = os.path.join(REPO, "config", cfg["ground_stations_file"])
    cfg["time"].update(time_scale=TIME_SCALE, duration_s=DURATION_S)
    cfg["bell"] = {"t_acq_s": 1e-3, "n_runs": 30}
    cfg["link_emulator"] = {"test_period_s": 10.0, "data_plane": "batched"}
    cfg["launch"] = {"nodes": ["ephemeris", "link_emulator", "bell_test"]}
    for section in ("shadow", "recorder"):
        cfg.pop(section, None)
    if bag is not None:
        cfg["recorder"] = {"mode": "save", "rrd_path": str(tmp_path / "two.rrd"),
                           "bag_path": str(bag)}
        cfg["launch"]["nodes"].append("rerun_recorder")
        (tmp_path / "with_bag").mkdir()
        return write_graph_config(tmp_path / "with_bag", cfg)
    return write_graph_config(tmp_path, cfg)


def _tests(path) -> dict:
    out = {}
    for line in open(path, encoding="utf-8").read().splitlines():
        t = json.loads(line)
        key = (t[0], t[1])
        assert key not in out, f"test {key} published twice"
        out[key] = t
    return out


def test_whole_two_shards_and_two_hosts_give_the_same_tests(tmp_path):
    try:
        net = TwoHosts()
    except NetnsError as e:
        pytest.fail(f"cannot set up the test network: {e}")
    path = walker_100(tmp_path)
    bag = tmp_path / "two_bag"      # the two shards' run is recorded by shard 1's recorder
    with_bag = walker_100(tmp_path, bag)
    procs, logs, runs = [], [], {}
    out = {k: tmp_path / f"{k}.jsonl" for k in ("whole", "two", "hosts")}

    def collect(name, topics, host=None):
        args = ["-c", COLLECTOR, str(out[name]), *topics]
        if host is None:
            p = subprocess.Popen([sys.executable, *args], start_new_session=True)
        else:
            p, log = net.popen(host, args, tmp_path / f"{name}_collector.log")
            logs.append(log)
        procs.append(p)
        return p

    shards = [f"batches/shard{k}of2/bell" for k in (1, 2)]
    try:
        collectors = [collect("whole", ["/whole/batches/bell"]),
                      collect("two", [f"/two/{t}" for t in shards]),
                      collect("hosts", [f"/{t}" for t in shards], host="b")]
        # the second shards first: their nodes wait for the clock that comes with shard 1's
        # ephemeris, which starts it once it has seen every node of the graph
        runs["two_2"] = LaunchRun(with_bag, "--namespace", "two", "--nodes",
                                  "link_emulator,bell_test", "--shard", "2/2")
        py = ["-m", "bellshadow_ros.cli", "launch", path]
        b, log = net.popen("b", py + ["--nodes", "link_emulator,bell_test", "--shard", "2/2"],
                           tmp_path / "hosts_b.log")
        a, log_a = net.popen("a", py + ["--shard", "1/2"], tmp_path / "hosts_a.log")
        procs += [b, a]
        logs += [log, log_a]
        runs["whole"] = LaunchRun(path, "--namespace", "whole")
        runs["two_1"] = LaunchRun(with_bag, "--namespace", "two", "--shard", "1/2")
        # the clock owners end with their sim duration, the second shards with the run
        bound_s = 60.0 + 3 * DURATION_S / TIME_SCALE
        codes = {k: r.finish(timeout_s=bound_s) for k, r in runs.items() if k != "two_2"}
        codes["two_2"] = runs["two_2"].finish(timeout_s=60)
        codes["hosts_a"] = a.wait(timeout=bound_s)
        codes["hosts_b"] = b.wait(timeout=60)
        for c in collectors:    # each has had every test acknowledged: drain, then exit
            c.send_signal(signal.SIGINT)
        for c in collectors:
            c.wait(timeout=30)
    finally:
        for p in procs:
            stop_group(p)
        for r in runs.values():
            if r.proc.poll() is None:
                r.proc.send_signal(signal.SIGINT)
            r.finish()
        for log in logs:
            log.close()
        net.delete()
    text = {k: r.text() for k, r in runs.items()}
    text["hosts_a"] = (tmp_path / "hosts_a.log").read_text()
    text["hosts_b"] = (tmp_path / "hosts_b.log").read_text()
    assert all(c == 0 for c in codes.values()), {k: (c, text[k][-2000:])
                                                 for k, c in codes.items() if c != 0}
    for k in ("whole", "two_1", "hosts_a"):    # each clock owner saw every node first
        assert "sim start" in text[k] and "without them" not in text[k], text[k][-3000:]
    whole, two, hosts = (_tests(out[k]) for k in ("whole", "two", "hosts"))
    passed = sum(t[10] for t in whole.values())
    print(f"walker_100 batched: {len(whole)} tests on {len({k[0] for k in whole})} links "
          f"({passed} passed), whole = two shards = two hosts")
    assert len(whole) >= 100 and 0 < passed, (len(whole), passed)
    assert all(t[13] == 0 for t in whole.values()), "windows lost"
    for name, got in (("two shards", two), ("two hosts", hosts)):
        assert set(got) == set(whole), (name, "only whole:", sorted(set(whole) - set(got))[:5],
                                        "only here:", sorted(set(got) - set(whole))[:5])
        for key, t in whole.items():
            assert got[key] == t, (name, key, t, got[key])
    # the recorder of a sharded graph records every shard's windows: published = recorded +
    # dropped, the bag's windows those of both shards' topics
    from rosbags.rosbag2 import Reader

    from bellshadow_ros.viz.bag import bag_typestore
    store, per_topic = bag_typestore(), {}
    with Reader(str(bag)) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic.endswith("/counts") and "/batches/" in conn.topic:
                m = store.deserialize_cdr(raw, conn.msgtype)
                per_topic[conn.topic] = per_topic.get(conn.topic, 0) + sum(
                    len(b.window_index) for b in m.batches)
    assert set(per_topic) == {f"/two/batches/shard{k}of2/counts" for k in (1, 2)}, per_topic
    stop = re.findall(r"of (\d+) windows published \(.*?\), (\d+) recorded, (\d+) dropped",
                      text["two_1"])
    published, recorded, dropped = (int(x) for x in stop[-1])
    assert recorded == sum(per_topic.values()) and published == recorded + dropped, \
        (stop[-1], per_topic)
