"""rosbag2 recording of a live graph (recorder.bag_path), read back with `rosbags` (a reader
this project did not write), and `bellshadow replay` of that bag reproducing the recorded
verdicts test by test."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from rosproc import LaunchRun, ended_with_the_run, write_graph_config

from bellshadow_ros.core.earth.time import utc_to_unix_ns
from bellshadow_ros.replay import replayed_topics

START = "2026-06-21T00:06:00Z"
#: Both links are up the whole span (NYC overhead 88 s in, Boston 113 s in): about 120 Bell
#: tests a link, two shadows.
DURATION_S = 120.0
STATIONS = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
            {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}]
LINKS = ("ring_00__nyc", "ring_00__boston")


def config(tmp_path, bag: str, nodes) -> dict:
    """One satellite passing over NYC and Boston (overhead about 90 and 115 sim s after
    START)."""
    return {"time": {"start_utc": START, "time_scale": 10.0, "duration_s": DURATION_S},
            "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1,
                                             "raan_deg": 197.0, "phase_deg": 12.2,
                                             "epoch_utc": "2026-06-21T00:00:00Z"}]},
            "ground_stations": STATIONS,
            # each link's own topics in the bag (batched: the test that sets it)
            "link_emulator": {"data_plane": "per_link"},
            "shadow": {"grid_step_deg": 10.0, "period_s": 60.0},
            "recorder": {"mode": "save", "rrd_path": str(tmp_path / "out" / "graph.rrd"),
                         "bag_path": bag},
            "launch": {"nodes": nodes}}


def read_bag(path):
    from rosbags.rosbag2 import Reader

    from bellshadow_ros.viz.bag import bag_typestore
    store = bag_typestore()
    by_topic, times = {}, {}
    with Reader(path) as reader:
        for conn, log_ns, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
            times.setdefault(conn.topic, []).append(log_ns)
    return by_topic, times


def verdicts(by_topic) -> dict:
    """(link, first window, last window) -> (S mean, sigma, passed, runs, undefined runs) of
    every BellTest."""
    out = {}
    for lid in LINKS:
        for t in by_topic.get(f"/links/{lid}/bell", []):
            out[(lid, t.first_window_index, t.last_window_index)] = (
                t.s_mean, t.s_sigma, t.passed, t.n_runs, t.n_undefined_runs, tuple(t.s_per_run))
    return out


def check_summary(summary, by_topic, text, bag):
    """The end-of-run summary equals the one recomputed here from the bag: every test the
    recorder heard (per link and sim time, from the per-link topics and /bell_tests alike), the
    longest run of consecutive passes, the best S - n sigma, the mean QBER; per scenario the
    largest summed shadow area of one instant."""
    tests = {}
    for t in [t for lid in LINKS for t in by_topic.get(f"/links/{lid}/bell", [])] + [
            t for a in by_topic["/bell_tests"] for t in a.tests]:
        ns = t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
        tests.setdefault(t.link_id, {}).setdefault(ns, t)
    assert set(summary["links"]) == set(tests)
    for lid, by_t in tests.items():
        got = summary["links"][lid]
        order = [by_t[k] for k in sorted(by_t)]
        assert got["tests"] == len(order) and got["passed"] == sum(t.passed for t in order)
        longest = run_len = 0
        for t in order:
            run_len = run_len + 1 if t.passed else 0
            longest = max(longest, run_len)
        assert got["longest_passing_run"] == longest
        margins = [t.s_mean - t.n_sigma * t.s_sigma for t in order if not t.n_undefined_runs]
        margins = [m for m in margins if np.isfinite(m)]
        assert got["best_margin"] == (max(margins) if margins else None)
        qbers = [t.qber for t in order if np.isfinite(t.qber)]
        if qbers:
            assert got["mean_qber"] == pytest.approx(np.mean(qbers), rel=1e-12)
        row = [x for x in text.splitlines() if x.strip().startswith(lid + " ")]
        assert row and f"{got['passed']}/{got['tests']}" in row[0].replace(" ", ""), text[-3000:]
    areas = {}
    for m in by_topic["/shadows/single_downlink"]:
        ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        areas[ns] = areas.get(ns, 0.0) + m.shadow_area_m2
    assert summary["shadows"]["single_downlink"]["peak_area_km2"] == pytest.approx(
        max(areas.values()) / 1e6, rel=1e-12)
    assert summary["files"]["bag"] == bag and summary["files"]["recordings"]
    assert "Run summary (" in text


def test_a_recorded_bag_reads_back_and_replays_to_the_same_verdicts(tmp_path):
    rec_dir, rep_dir = tmp_path / "record", tmp_path / "replay"
    rec_dir.mkdir()
    rep_dir.mkdir()
    bag = str(tmp_path / "graph_bag")
    summary_json = tmp_path / "summary.json"
    run = LaunchRun(write_graph_config(rec_dir, config(
        rec_dir, bag, ["ephemeris", "link_emulator", "bell_test", "shadow", "rerun_recorder"])),
        "--summary-json", str(summary_json))
    assert run.finish(timeout_s=150) == 0, run.text()
    assert ended_with_the_run(run.text()), run.text()

    by_topic, times = read_bag(bag)
    check_summary(json.loads(summary_json.read_text()), by_topic, run.text(), bag)
    for topic in ("/clock", "/diagnostics", "/bell_tests", "/shadows/single_downlink",
                  "/constellation/ephemeris", "/links/geometry", "/ground_stations",
                  *(f"/links/{lid}/{kind}" for lid in LINKS for kind in ("counts", "bell"))):
        assert by_topic.get(topic), (topic, sorted(by_topic))
    # log times are sim time: within the pass, not today's wall clock
    start = utc_to_unix_ns(START)
    for topic, ts in times.items():
        assert all(start <= t <= start + int((DURATION_S + 5) * 1e9) for t in ts), topic
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in by_topic["/clock"]]
    assert clock == sorted(clock)
    recorded = verdicts(by_topic)
    assert len(recorded) >= 4, recorded
    assert {lid for lid, _, _ in recorded} == set(LINKS)
    assert set(replayed_topics(by_topic)) >= {"/clock", f"/links/{LINKS[0]}/counts"}
    assert "/bell_tests" not in replayed_topics(by_topic)

    # the replay, recorded by its own recorder into a second bag
    bag2 = str(tmp_path / "replay_bag")
    path2 = write_graph_config(rep_dir, config(rep_dir, bag2, ["bell_test"]))
    out = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "replay", bag, path2,
                          "--nodes", "bell_test,rerun_recorder"], capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stdout[-5000:] + out.stderr[-3000:]
    assert "[replay] published " in out.stdout, out.stdout[-3000:]
    assert "also publish" not in out.stdout and "Traceback" not in out.stdout, out.stdout
    replayed = verdicts(read_bag(bag2)[0])
    # The bag holds what the recorder heard from the moment it subscribed (it starts a few
    # seconds after the clock): the recorded tests whose windows all are in the bag come back,
    # value for value; windows_lost is not compared (a replay counts the windows before the
    # bag's first as lost).
    first = {lid: min(t.window_index for t in by_topic[f"/links/{lid}/counts"]) for lid in LINKS}
    whole = {k: v for k, v in recorded.items() if k[1] >= first[k[0]]}
    assert len(whole) >= 0.8 * len(recorded), (len(whole), len(recorded))
    print(f"recorded {len(recorded)} tests, {len(whole)} with every window in the bag")
    missing = sorted(set(whole) - set(replayed))
    assert not missing, (missing[:5], out.stdout[-3000:])
    def same(a, b):      # exactly equal; an undefined run's S is NaN in both
        return a[2:5] == b[2:5] and all(
            np.array_equal(np.array(x, float), np.array(y, float), equal_nan=True)
            for x, y in ((a[:2], b[:2]), (a[5], b[5])))
    differ = [k for k in whole if not same(replayed[k], whole[k])]
    assert not differ, (differ[:5], [(whole[k][:3], replayed[k][:3]) for k in differ[:5]])
    assert os.path.isfile(os.path.join(bag2, "metadata.yaml"))


def test_a_batched_graph_records_every_window_and_test_of_its_batch_topics(tmp_path):
    """link_emulator.data_plane batched: the bag holds batches/counts (LinkCountsBatch) and
    batches/bell (BellTestArray) instead of per-link topics; every window the emulator
    published is recorded (its tally against each link's sequence numbers in the batches),
    each logged at its header stamp, and the summary counts the tests of the batches."""
    bag = str(tmp_path / "graph_bag")
    summary_json = tmp_path / "summary.json"
    cfg = config(tmp_path, bag, ["ephemeris", "link_emulator", "bell_test", "rerun_recorder"])
    cfg["link_emulator"] = {"data_plane": "batched"}
    cfg["shadow"]["scenarios"] = []
    run = LaunchRun(write_graph_config(tmp_path, cfg), "--summary-json", str(summary_json))
    assert run.finish(timeout_s=150) == 0, run.text()
    by_topic, times = read_bag(bag)
    assert not [t for t in by_topic if t.startswith("/links/") and t != "/links/geometry"], \
        sorted(by_topic)
    batches, arrays = by_topic["/batches/counts"], by_topic["/batches/bell"]
    for m, log_ns in zip(batches, times["/batches/counts"]):
        assert log_ns == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
    seqs = {}
    for m in batches:
        for b in m.batches:
            seqs.setdefault(b.link_id, []).extend(int(s) for s in b.sequence)
    assert set(seqs) == set(LINKS)
    for lid, got in seqs.items():     # from the first the bag heard, every window, in order
        assert got == list(range(got[0], got[0] + len(got))), lid
    # every window published is in the bag or counted as dropped (a bag reader matched late
    # on a loaded machine misses the first ones: counted, never silent)
    stop = [m for m in re.finditer(r"of (\d+) windows published \(.*?\), (\d+) recorded, "
                                   r"(\d+) dropped", run.text())]
    assert stop, run.text()[-3000:]
    published, recorded, dropped = (int(x) for x in stop[-1].groups())
    line = stop[-1].group(0)
    assert recorded == sum(len(v) for v in seqs.values()), (line, seqs.keys())
    assert published == recorded + dropped == sum(got[-1] + 1 for got in seqs.values()), line
    tests = [t for a in arrays for t in a.tests]
    assert {t.link_id for t in tests} == set(LINKS) and len(tests) >= 4
    summary = json.loads(summary_json.read_text())
    for lid in LINKS:
        assert summary["links"][lid]["tests"] == len({
            t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
            for t in tests + [t for a in by_topic["/bell_tests"] for t in a.tests]
            if t.link_id == lid})

    # the replay feeds batches/counts back through bell_test and compares its tests
    assert "/batches/counts" in replayed_topics(by_topic)
    rep_dir = tmp_path / "replay"
    rep_dir.mkdir()
    cfg2 = config(rep_dir, str(tmp_path / "replay_bag"), ["bell_test"])
    cfg2["link_emulator"] = {"data_plane": "batched"}
    cfg2["shadow"]["scenarios"] = []
    out = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "replay", bag,
                          write_graph_config(rep_dir, cfg2), "--nodes", "bell_test"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout[-5000:] + out.stderr[-3000:]
    line = [x for x in out.stdout.splitlines() if "[replay] replayed " in x]
    n = len({(t.link_id, t.first_window_index) for t in tests})
    assert line and f"replayed {n} tests, {n} equal to the recorded" in line[0], \
        (n, out.stdout[-3000:])
