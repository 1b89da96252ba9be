"""A bag of a 1000-satellite run recorded beside a CPU hog: config/walker_1000.yaml (1000
satellites, 100 stations, 100 000 links, the batched data plane), the nodes ephemeris,
link_emulator, bell_test and rerun_recorder (recorder.bag_path), 21 sim s (three test
periods: about 400 000 windows). Read back with `rosbags` (a reader this project did not
write): every window the emulator published is in the bag, or counted as dropped by the
recorder's stop line and summary (published = recorded + dropped, exactly), each link's
windows consecutive from the first the bag heard, and every message logged at its header stamp
(the sim time it carries; one stamped 0, at the newest stamp before it)."""

from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys

import yaml
from rosproc import LaunchRun, write_graph_config

from bellshadow_ros.core.earth.time import utc_to_unix_ns

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DURATION_S = 21.0
HOG = "import os\nos.sched_setaffinity(0, {0})\nwhile True:\n    pass\n"


def walker_1000(tmp_path) -> str:
    with open(os.path.join(REPO, "config", "walker_1000.yaml"), encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    cfg["ground_stations_file"] = os.path.join(REPO, "config", cfg["ground_stations_file"])
    cfg["time"].update(duration_s=DURATION_S)
    cfg["recorder"] = {"mode": "save", "rrd_path": str(tmp_path / "w.rrd"),
                       "bag_path": str(tmp_path / "bag")}
    cfg.pop("shadow", None)
    cfg["launch"] = {"nodes": ["ephemeris", "link_emulator", "bell_test", "rerun_recorder"]}
    return write_graph_config(tmp_path, cfg)


def test_a_1000_satellite_bag_beside_a_hog_holds_every_window_or_counts_it(tmp_path):
    from rosbags.rosbag2 import Reader

    from bellshadow_ros.viz.bag import bag_typestore
    summary_json = tmp_path / "summary.json"
    hog = subprocess.Popen([sys.executable, "-c", HOG])
    try:
        path = walker_1000(tmp_path)
        run = LaunchRun(path, "--summary-json", str(summary_json))
        code = run.finish(timeout_s=420)
    finally:
        hog.kill()
        hog.wait(timeout=10)
    assert code == 0, run.text()[-4000:]
    store = bag_typestore()
    start_ns = utc_to_unix_ns(yaml.safe_load(open(path, encoding="utf-8"))["time"]["start_utc"])
    end_ns = start_ns + int((DURATION_S + 5) * 1e9)
    seqs, stamps_off, topics, geometry = {}, [], set(), []
    with Reader(str(tmp_path / "bag")) as reader:
        for conn, log_ns, raw in reader.messages():
            topics.add(conn.topic)
            # every message of the graph starts with its stamp (a header's, or /clock's):
            # CDR encapsulation, then int32 sec and uint32 nanosec
            sec, nanosec = struct.unpack_from("<iI", raw, 4)
            stamp_ns = sec * 10**9 + nanosec
            # stamped 0 (a node's diagnostics before sim time began): logged at the newest
            # stamp before it (viz/bag.py), within the run
            if (log_ns != stamp_ns if stamp_ns else not start_ns <= log_ns <= end_ns):
                stamps_off.append((conn.topic, log_ns, sec, nanosec))
            if conn.topic == "/links/geometry":     # the default: only the visible rows
                g = store.deserialize_cdr(raw, conn.msgtype)
                geometry.append((len(g.satellite_ids), len(g.link_id), all(g.visible)))
            if conn.topic == "/batches/counts":
                for b in store.deserialize_cdr(raw, conn.msgtype).batches:
                    seqs.setdefault(b.link_id, []).extend(int(s) for s in b.sequence)
    assert not stamps_off, stamps_off[:5]
    # every sample covers the 1000 satellites; its rows are the few thousand visible links of
    # 100 000 (so the plan stays that of every satellite: the sequences below run unbroken)
    assert geometry and all(n == 1000 and 0 < rows < 20_000 and vis
                            for n, rows, vis in geometry), geometry[:5]
    assert {"/batches/counts", "/batches/bell", "/clock", "/links/geometry"} <= topics, topics
    assert not [t for t in topics if t.startswith("/links/") and t != "/links/geometry"]
    for lid, got in seqs.items():     # from the first the bag heard, every window, in order
        assert got == list(range(got[0], got[0] + len(got))), lid
    stop = list(re.finditer(r"of (\d+) windows published \(.*?\), (\d+) recorded, (\d+) "
                            r"dropped", run.text()))
    assert stop, run.text()[-3000:]
    published, recorded, dropped = (int(x) for x in stop[-1].groups())
    in_bag = sum(len(v) for v in seqs.values())
    print(f"1000 satellites: {published} windows published on {len(seqs)} links, {recorded} "
          f"recorded, {dropped} dropped (counted)")
    assert recorded == in_bag, (stop[-1].group(0), in_bag)
    assert published == recorded + dropped == sum(got[-1] + 1 for got in seqs.values()), \
        stop[-1].group(0)
    assert published >= 200_000 and len(seqs) >= 1000, (published, len(seqs))
    summary = json.loads(summary_json.read_text())
    assert summary["bag"]["windows_published"] == published, summary["bag"]
    assert summary["bag"]["windows_recorded"] == recorded, summary["bag"]
    assert summary["bag"]["windows_dropped"] == dropped, summary["bag"]
    assert summary["bag"]["published_from"] == "final tally", summary["bag"]
