"""The bag under load: `bellshadow launch` stopped with SIGINT while its recorder writes a bag
for many links at a high time scale (two busy processes beside it), the bag read back with
`rosbags`; every window the emulator published (its own count, logged at its stop) is in it or
counted as dropped. The bag's pieces without ROS processes (the CDR sequence reader, the writer
thread's tally, the emulators' tallies), and `bellshadow replay` with the recording's own
config and of damaged bags."""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest
from rosproc import LaunchRun, write_graph_config

from bellshadow_ros.core.earth.time import utc_to_unix_ns

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
START = "2026-06-21T00:00:00Z"
T0_NS = utc_to_unix_ns(START)


def _bytes(msg) -> bytes:
    from rclpy.serialization import serialize_message
    return bytes(serialize_message(msg))


def counts_msg(seq: int, lid: str = "sat__nyc", stamp_ns: int = T0_NS):
    from bellshadow_msgs.msg import CoincidenceCounts
    m = CoincidenceCounts(link_id=lid, scenario="single_downlink", source="count",
                          window_index=1000 + seq, sequence=seq, n_settings_a=2,
                          n_settings_b=2, setting_angles_a_deg=[0.0, 45.0],
                          setting_angles_b_deg=[22.5, 67.5], chsh_a=[0, 1], chsh_b=[0, 1],
                          counts=list(range(16)))
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    m.header.frame_id = "frame"
    return m


def test_window_sequences_are_read_from_the_cdr_bytes():
    """The sequence numbers read from serialised bytes (no deserialising) equal the fields of
    each window message type, one window or a batch."""
    from bellshadow_msgs.msg import CoincidenceCountsBatch, DetectorClicks, DetectorClicksBatch
    from bellshadow_ros.viz.bag import WINDOW_LAYOUTS, window_sequences
    cases = {"bellshadow_msgs/msg/CoincidenceCounts": (counts_msg(77), [77]),
             "bellshadow_msgs/msg/DetectorClicks": (
                 DetectorClicks(link_id="abc", end="a", sequence=2**40 + 3,
                                time_tags_ps=[5, 6]), [2**40 + 3]),
             "bellshadow_msgs/msg/CoincidenceCountsBatch": (
                 CoincidenceCountsBatch(link_id="a", scenario="swap", source="click",
                                        window_start_ns=[1, 2, 3], window_end_ns=[2, 3, 4],
                                        window_index=[7, 8, 9], sequence=[9, 10, 11]),
                 [9, 10, 11]),
             "bellshadow_msgs/msg/DetectorClicksBatch": (
                 DetectorClicksBatch(link_id="abcde", end="b", window_start_ns=[1, 2],
                                     window_end_ns=[2, 3], window_index=[1, 2],
                                     sequence=[4, 5]), [4, 5])}
    assert set(cases) == set(WINDOW_LAYOUTS)
    for type_name, (msg, want) in cases.items():
        assert list(window_sequences(_bytes(msg), *WINDOW_LAYOUTS[type_name])) == want
    with pytest.raises(ValueError, match="not a window message"):
        window_sequences(b"\x00\x01\x00\x00" + b"\x00" * 10, 3, False)


def link_batch(per_link: dict, stamp_ns: int = T0_NS):
    """A LinkCountsBatch of ``{link id: [sequence numbers]}`` (consecutive windows each)."""
    from bellshadow_msgs.msg import CoincidenceCountsBatch, LinkCountsBatch
    m = LinkCountsBatch()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    for lid, seqs in per_link.items():
        n = len(seqs)
        m.batches.append(CoincidenceCountsBatch(
            link_id=lid, scenario="single_downlink", source="count",
            window_start_ns=list(range(n)), window_end_ns=list(range(1, n + 1)),
            window_index=list(range(100, 100 + n)), sequence=list(seqs), n_settings_a=2,
            n_settings_b=2, setting_angles_a_deg=[0.0, 45.0], setting_angles_b_deg=[22.5, 67.5],
            chsh_a=[0, 1], chsh_b=[0, 1], key_a=[], key_b=[0, 1], counts=list(range(16 * n)),
            singles_a=[1] * n, singles_b=[2] * n, accidentals_expected=[0.5] * n,
            coincidence_window_s=1e-9))
    return m


def test_link_batch_sequences_are_read_from_the_cdr_bytes():
    """Each link's sequence numbers of a LinkCountsBatch (the batched data plane), read from
    its serialised bytes without deserialising, equal its fields; bytes cut short are
    refused."""
    from bellshadow_ros.viz.bag import link_batch_sequences
    want = {"ring_00__nyc": [4, 5, 6], "ring_01__boston_x": [0], "r__dc": list(range(30))}
    cdr = _bytes(link_batch(want))
    assert [(lid, list(seqs)) for lid, seqs in link_batch_sequences(cdr)] == list(want.items())
    assert link_batch_sequences(_bytes(link_batch({}))) == []
    with pytest.raises(ValueError, match="not a LinkCountsBatch|a sequence of"):
        link_batch_sequences(cdr[: len(cdr) // 2])


def test_a_bag_log_counts_each_links_windows_of_a_batched_topic(tmp_path):
    """A batched topic's windows are counted per link (each link's own sequence numbers):
    a gap in one link's is that many windows missed; published = recorded + dropped."""
    from bellshadow_ros.viz.bag import LINK_BATCH_TYPE, BagLog, qos
    bag = BagLog(str(tmp_path / "bag"), fallback_ns=T0_NS)
    topic = "/batches/counts"
    bag.add_topic(topic, LINK_BATCH_TYPE, qos(True, False, True, 0))
    bag.offer(topic, _bytes(link_batch({"a__x": [0, 1, 2], "b__x": [0]})))
    bag.offer(topic, _bytes(link_batch({"a__x": [5, 6], "b__x": [1, 2]})))   # a: 3, 4 lost
    bag.close()
    w = bag.window_counts()[topic]
    assert (w["published"], w["recorded"], w["missed"]) == (10, 8, 2)
    assert w["recorded"] + w["dropped"] == w["published"]


def test_a_bag_log_counts_every_window_recorded_or_dropped(tmp_path):
    """Windows with gaps in their sequence numbers, through a writer queue too small for all of
    them: the bag holds ``recorded`` windows, each logged at its header stamp; published =
    recorded + dropped; metadata.yaml is written at close."""
    from rosbags.rosbag2 import Reader

    from bellshadow_ros.viz.bag import BagLog, bag_typestore, qos
    bag = BagLog(str(tmp_path / "bag"), fallback_ns=T0_NS, max_queued_bytes=20_000)
    topic = "/links/sat__nyc/counts"
    bag.add_topic(topic, "bellshadow_msgs/msg/CoincidenceCounts", qos(True, False, True, 0))
    sent = [s for s in range(3, 3000) if s % 7]           # 0..2 and every 7th never sent
    for s in sent:
        bag.offer(topic, _bytes(counts_msg(s, stamp_ns=T0_NS + s * 10**6)))
    bag.close()
    w = bag.window_counts()[topic]
    assert w["published"] == sent[-1] + 1
    assert w["missed"] == sent[-1] + 1 - len(sent)
    assert w["recorded"] + w["overflow"] == len(sent)
    assert w["recorded"] + w["dropped"] == w["published"]
    assert os.path.isfile(tmp_path / "bag" / "metadata.yaml")
    store = bag_typestore()
    seqs = []
    with Reader(tmp_path / "bag") as reader:
        for conn, log_ns, raw in reader.messages():
            m = store.deserialize_cdr(raw, conn.msgtype)
            assert log_ns == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            seqs.append(m.sequence)
    assert len(seqs) == w["recorded"] and set(seqs) <= set(sent)


def test_windows_an_emulator_tallied_and_the_bag_never_heard_are_dropped(tmp_path):
    """Two emulators' tallies (one of them restarted: its runs add up) against what the bag
    heard: a topic heard in part, a topic never heard; windows after the last one heard are
    'unheard' while the bag is open, dropped once it is closed; a final tally is not replaced
    by an older periodic one."""
    from bellshadow_ros.viz.bag import BagLog, qos
    bag = BagLog(str(tmp_path / "bag"), fallback_ns=T0_NS)
    heard, never = "/links/sat__nyc/counts", "/links/sat__bos/counts"
    bag.add_topic(heard, "bellshadow_msgs/msg/CoincidenceCounts", qos(True, False, True, 0))
    assert bag.tally_state == "none"
    for s in range(10):
        bag.offer(heard, _bytes(counts_msg(s, stamp_ns=T0_NS + s * 10**6)))
    bag.tally("/link_emulator_shard1of2", 1, False, [heard], [12])
    bag.tally("/link_emulator_shard2of2", 1, False, [never], [5])
    assert bag.tally_state == "periodic" and not bag.all_heard()
    bag.tally("/link_emulator_shard1of2", 1, True, [heard], [15])
    bag.tally("/link_emulator_shard1of2", 1, False, [heard], [13])     # older: ignored
    bag.tally("/link_emulator_shard2of2", 1, True, [never], [5])
    bag.tally("/link_emulator_shard2of2", 2, True, [never], [3])       # its restart
    assert bag.tally_state == "final" and not bag.all_heard()
    with pytest.raises(ValueError, match="2 topics, 1 counts"):
        bag.tally("/x", 1, True, [heard, never], [1])
    open_counts = bag.window_counts()
    assert open_counts[heard]["published"] == 15 and open_counts[heard]["unheard"] == 5
    assert open_counts[never]["unheard"] == 8 and open_counts[never]["dropped"] == 0
    bag.close()
    w = bag.window_counts()
    assert w[heard] == {"published": 15, "recorded": 10, "dropped": 5, "missed": 5,
                        "overflow": 0, "unheard": 0}
    assert w[never] == {"published": 8, "recorded": 0, "dropped": 8, "missed": 8,
                        "overflow": 0, "unheard": 0}


# ---------------------------------------------------------------------- the graph under load

def load_config(tmp_path, bag: str, time_scale: float) -> dict:
    """A Walker constellation of 100 satellites over the US East stations: many links at
    once, 30 windows a sim second each."""
    return {"time": {"start_utc": START, "time_scale": time_scale, "duration_s": 0.0},
            "constellation": {"synthetic": [{"kind": "walker_delta", "total": 100,
                                             "planes": 10, "phasing": 1,
                                             "altitude_m": 550000.0, "inclination_deg": 53.0}]},
            "ground_stations_file": os.path.join(ROOT, "config", "us_east_stations.yaml"),
            "links": {"space_links": False},
            # each link's own counts topic, accounted per topic (the batched plane's bag under
            # a hog: test_constellation_bag)
            "link_emulator": {"data_plane": "per_link"},
            "recorder": {"mode": "save", "rrd_path": str(tmp_path / "out" / "load.rrd"),
                         "bag_path": bag},
            "launch": {"nodes": ["ephemeris", "link_emulator", "bell_test", "rerun_recorder"]}}


def stamp_ns(msg) -> int:
    """The header stamp (or /clock's time) a message of the graph starts with, ns."""
    t = msg.clock if hasattr(msg, "clock") else msg.header.stamp
    return t.sec * 10**9 + t.nanosec


def diagnostics(by_topic, node: str) -> list[dict]:
    """The values of ``node``'s statuses on /diagnostics, in the order recorded."""
    out = []
    for m in by_topic.get("/diagnostics", []):
        for s in m.status:
            if s.name.split(":")[0].strip().split("/")[-1] == node:
                out.append({kv.key: kv.value for kv in s.values})
    return out


def test_sigint_under_load_leaves_a_finished_bag_with_every_window_accounted_for(tmp_path):
    from rosbags.rosbag2 import Reader

    from bellshadow_ros.viz.bag import WINDOW_LAYOUTS, bag_typestore
    bag = str(tmp_path / "load_bag")
    summary_json = tmp_path / "summary.json"
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    run = None
    try:
        run = LaunchRun(write_graph_config(tmp_path, load_config(tmp_path, bag, 50.0)),
                        "--summary-json", str(summary_json))
        # under way: the bag's MCAP has grown past 12 MB (mostly the ephemerides, about 15 kB
        # a sim second, and the windows of many links; about 800 sim s; bounded wait)
        deadline = time.monotonic() + 300.0
        grown = False
        while time.monotonic() < deadline and run.proc.poll() is None and not grown:
            mcaps = [os.path.join(bag, f) for f in os.listdir(bag) if f.endswith(".mcap")] \
                if os.path.isdir(bag) else []
            grown = any(os.path.getsize(f) > 12 * 2**20 for f in mcaps)
            time.sleep(0.2)
        assert grown, run.text()[-5000:]
        os.kill(run.proc.pid, signal.SIGINT)
        assert run.finish(timeout_s=120) == 0, run.text()[-5000:]
    finally:
        for p in busy:
            p.kill()
            p.wait(timeout=10)
        if run is not None and run.proc.poll() is None:
            run.proc.kill()
            run.proc.wait(timeout=10)
    text = run.text()
    assert "interrupted: stopping the graph" in text, text[-3000:]
    stopped = [x for x in run.lines if "] stopped in " in x]
    assert stopped and "rerun_recorder exit code 0" in stopped[-1], text[-3000:]

    # the bag is finished: metadata.yaml, an MCAP rosbags reads to its end
    assert os.path.isfile(os.path.join(bag, "metadata.yaml")), os.listdir(bag)
    store = bag_typestore()
    by_topic, types, seqs = {}, {}, {}
    unstamped = 0
    with Reader(bag) as reader:
        for conn, log_ns, raw in reader.messages():
            m = store.deserialize_cdr(raw, conn.msgtype)
            by_topic.setdefault(conn.topic, []).append(m)
            types[conn.topic] = conn.msgtype
            ns = stamp_ns(m)
            if ns:      # every message's log time is its header stamp
                assert log_ns == ns, (conn.topic, log_ns, ns)
            else:       # a status (or an empty final tally) before the clock started: at
                unstamped += 1    # the newest stamp before it
                assert conn.topic in ("/diagnostics", "/link_emulator/windows_published") \
                    and log_ns >= T0_NS, (conn.topic, log_ns)
            if conn.msgtype in WINDOW_LAYOUTS:
                s = m.sequence
                seqs.setdefault(conn.topic, []).extend([s] if isinstance(s, int) else list(s))
    assert unstamped <= len(by_topic.get("/diagnostics", [])) + 1

    # the emulator's own count, logged at its stop (independent of the recorder)
    said = [re.search(r"published (\d+) windows on (\d+) topics", x) for x in run.lines
            if x.startswith("[link_emulator]")]
    said = [m for m in said if m]
    assert len(said) == 1, text[-3000:]
    n_published, n_topics = int(said[0].group(1)), int(said[0].group(2))
    assert n_published > 0 and n_topics > 0, said[0].group(0)

    # every window the emulator published is in the bag or counted as dropped
    summary = json.loads(summary_json.read_text())
    told = [x for x in run.lines if x.startswith(("[link_emulator]", "[rerun_recorder]"))
            and ("tally" in x or "windows" in x or "bag " in x)]
    assert summary["bag"]["tally"] is True, (summary["bag"], told[-10:])
    windows = summary["bag"]["windows"]
    # count-mode links only: their counts are the only window topics (no clicks subscribed)
    assert windows and all(t.endswith("/counts") for t in windows), sorted(windows)[:20]
    # the topics the emulator published on (the others: links not visible in the run)
    assert len([t for t, w in windows.items() if w["published"]]) == n_topics, n_topics
    counts_topics = list(windows)
    assert len([t for t in counts_topics if seqs.get(t)]) >= 3, sorted(windows)
    for topic, w in windows.items():
        got = seqs.get(topic, [])
        assert got == sorted(set(got)), topic            # each window once, in order
        assert w["recorded"] == len(got), (topic, w, len(got))
        assert w["recorded"] + w["dropped"] == w["published"], (topic, w)
        assert not got or got[-1] < w["published"], (topic, w, got[-1])
        assert w["published"] - len(got) == w["dropped"], (topic, w)
    total = sum(w["published"] for w in windows.values())
    assert total == summary["bag"]["windows_published"] == n_published, (total, n_published)
    assert summary["bag"]["windows_recorded"] == sum(len(v) for v in seqs.values())
    assert summary["bag"]["windows_recorded"] + summary["bag"]["windows_dropped"] == n_published
    print(f"emulator: {n_published} windows on {n_topics} topics; bag: "
          f"{summary['bag']['windows_recorded']} recorded, "
          f"{summary['bag']['windows_dropped']} dropped")
    # ... and on /diagnostics: the recorder's last status counts no more than the summary
    rec = [d for d in diagnostics(by_topic, "rerun_recorder") if "bag_windows_recorded" in d]
    assert rec, sorted(by_topic)
    last = rec[-1]
    assert 0 < int(last["bag_windows_recorded"]) <= summary["bag"]["windows_recorded"]
    assert int(last["bag_windows_dropped"]) <= summary["bag"]["windows_dropped"]
    for key, value in last.items():
        if key.startswith("bag_dropped "):
            assert int(value) <= windows[key.split(" ", 1)[1]]["dropped"], key
    # the launcher's printed summary names the bag's windows
    assert f"of {total} windows published" in text, text[-3000:]


# ---------------------------------------------------------------------- replay

SMALL_STATIONS = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
                  {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}]


def small_config(tmp_path, bag: str) -> dict:
    """One satellite passing over NYC and Boston (as test_rosbag), 60 sim s with both links
    up (about 120 Bell tests)."""
    return {"time": {"start_utc": "2026-06-21T00:07:00Z", "time_scale": 10.0,
                     "duration_s": 60.0},
            "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1,
                                             "raan_deg": 197.0, "phase_deg": 12.2,
                                             "epoch_utc": "2026-06-21T00:00:00Z"}]},
            "ground_stations": SMALL_STATIONS,
            "recorder": {"mode": "save", "rrd_path": str(tmp_path / "out" / "small.rrd"),
                         "bag_path": bag},
            "launch": {"nodes": ["ephemeris", "link_emulator", "bell_test", "rerun_recorder"]}}


def replay_cli(bag, config, *args, timeout=400):
    return subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "replay", str(bag),
                           str(config), *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("recorded")
    bag = str(tmp / "small_bag")
    path = write_graph_config(tmp, small_config(tmp, bag))
    run = LaunchRun(path)
    assert run.finish(timeout_s=200) == 0, run.text()[-5000:]
    return bag, path


def test_replay_with_the_recording_config_compares_the_verdicts(recorded):
    bag, config = recorded
    rrd = os.path.join(os.path.dirname(bag), "out", "small.rrd")
    summary = os.path.join(os.path.dirname(bag), "out", "small.summary.json")
    before = {p: open(p, "rb").read() for p in (rrd, summary)}
    out = replay_cli(bag, config, "--nodes", "bell_test,rerun_recorder")
    assert out.returncode == 0, out.stdout[-5000:] + out.stderr[-3000:]
    assert "Traceback" not in out.stdout + out.stderr
    assert f"{bag} exists already: the replay is recorded to {bag}.replay" in out.stdout
    line = [x for x in out.stdout.splitlines() if "[replay] replayed " in x]
    assert line, out.stdout[-3000:]
    words = line[0].split()                 # [replay] replayed N tests, N equal to the recorded
    n, m = int(words[2]), int(words[4])
    assert n == m and n >= 20, line[0]
    assert os.path.isfile(os.path.join(f"{bag}.replay", "metadata.yaml"))
    # the recording and its run summary are left as they were; the replay's are beside them
    assert {p: open(p, "rb").read() for p in (rrd, summary)} == before
    assert f"the replay's recording (and run summary) go to {rrd[:-4]}.replay.rrd" in out.stdout
    assert os.path.isfile(rrd[:-4] + ".replay.rrd") and os.path.isfile(
        rrd[:-4] + ".replay.summary.json"), os.listdir(os.path.dirname(rrd))


def damaged(tmp_path, good: str, kind: str) -> str:
    path = str(tmp_path / kind)
    rng = random.Random(20261223)
    if kind == "missing":
        return path
    if kind in ("random_mcap", "random_mcap_no_metadata", "random_mcap_bad_metadata"):
        os.makedirs(path)
        with open(os.path.join(path, "x_0.mcap"), "wb") as f:
            f.write(rng.randbytes(100_000))
        if kind == "random_mcap":            # a metadata.yaml without its keys
            with open(os.path.join(path, "metadata.yaml"), "w") as f:
                f.write("rosbag2_bagfile_information: {}\n")
        elif kind == "random_mcap_bad_metadata":
            with open(os.path.join(path, "metadata.yaml"), "wb") as f:
                f.write(b"rosbag2_bagfile_information: [\n" + rng.randbytes(200))
        return path
    shutil.copytree(good, path)
    mcap = os.path.join(path, [f for f in os.listdir(path) if f.endswith(".mcap")][0])
    data = bytearray(open(mcap, "rb").read())
    if kind == "truncated":
        data = data[:len(data) // 2]
    else:                                    # corrupted: bytes overwritten all over it
        for _ in range(2000):
            data[rng.randrange(64, len(data) - 64)] = rng.randrange(256)
    with open(mcap, "wb") as f:
        f.write(data)
    return path


@pytest.mark.parametrize("kind", ["missing", "truncated", "corrupted", "random_mcap",
                                  "random_mcap_no_metadata", "random_mcap_bad_metadata"])
def test_a_damaged_bag_is_refused_with_one_line(recorded, tmp_path, kind):
    good, config = recorded
    bag = damaged(tmp_path, good, kind)
    out = replay_cli(bag, config, timeout=120)
    assert out.returncode == 2, (out.returncode, out.stdout[-2000:], out.stderr[-2000:])
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"bellshadow: {bag}: "), out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    assert "[replay] started" not in out.stdout     # refused before any node starts
