"""Supervision by `bellshadow launch`: restart policies, back-off and limit (no processes), then
the graph under the launcher with each node type killed by SIGKILL in turn mid-pass, and a clean
stop on SIGTERM. The recordings a killed and a restarted recorder leave are read back."""

import io
import os
import re
import signal
import subprocess
import threading
import time
import warnings

import numpy as np
import psutil
import pytest
import yaml
from rosproc import ended_with_the_run, write_graph_config

from bellshadow_ros import launcher
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.config.schema import Launch
from bellshadow_ros.core.earth.time import utc_to_unix_ns
from bellshadow_ros.core.fields import choices_of
from bellshadow_ros.core.graph.ephemeris import EphemerisModel
from bellshadow_ros.core.graph.supervision import (
    RESTART_POLICIES,
    Backoff,
    NodeRun,
    decide,
    recording_path,
    restart_policies,
    resume_config,
)
from bellshadow_ros.launcher import discovery_range, node_env
from bellshadow_ros.viz.recordings import bag_problem, recordings_report, rrd_has_footer
from bellshadow_ros.viz.sinks import rerun_cli

START = "2026-06-21T00:05:00Z"
STATIONS = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
            {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589}]
GRAPH = ["ephemeris", "link_emulator", "bell_test", "shadow", "rerun_recorder"]


def graph_config(tmp_path, **sections):
    """One satellite of a polar ring passing over NYC and Boston (overhead NYC about 180 sim s
    after START), the five nodes, the recorder saving into tmp_path/out."""
    cfg = {
        "time": {"start_utc": START, "time_scale": 10.0, "duration_s": 450.0},
        "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1,
                                         "raan_deg": 197.0, "phase_deg": 12.2,
                                         "epoch_utc": "2026-06-21T00:00:00Z"}]},
        "ground_stations": STATIONS,
        "shadow": {"grid_step_deg": 5.0, "period_s": 30.0},
        "recorder": {"mode": "save", "rrd_path": str(tmp_path / "out" / "graph.rrd")},
        "launch": {"nodes": GRAPH},
    }
    for key, value in sections.items():
        cfg[key] = dict(cfg.get(key, {}), **value)
    return cfg


# ---------------------------------------------------------------------- policies, no processes

@pytest.mark.parametrize("policy, name, rc, want", [
    ("on-failure", "link_emulator", -9, "restart"),
    ("on-failure", "link_emulator", 1, "restart"),
    ("on-failure", "link_emulator", 0, "stop"),
    ("on-failure", "link_emulator", 2, "stop"),       # configuration refused
    ("on-failure", "ephemeris", 0, "finished"),
    ("on-failure", "ephemeris", -9, "restart"),
    ("always", "rerun_recorder", 0, "restart"),
    ("always", "rerun_recorder", -15, "restart"),
    ("always", "ephemeris", 0, "finished"),           # the sim duration ends the graph
    ("always", "shadow", 2, "stop"),
    ("never", "shadow", -9, "stop"),
    ("never", "shadow", 0, "stop"),
    ("never", "ephemeris", 0, "finished"),
    ("never", "ephemeris", 1, "stop"),
])
def test_what_an_exit_leads_to(policy, name, rc, want):
    assert decide(policy, name, rc) == want


def test_an_unknown_policy_is_refused():
    with pytest.raises(ValueError, match="sometimes"):
        decide("sometimes", "shadow", 1)
    with pytest.raises(ValueError, match="--restart"):
        restart_policies({}, ["shadow"], "sometimes")


def test_backoff_doubles_from_half_a_second_to_eight_then_gives_up():
    b = Backoff()
    delays = [b.restart(100.0 + i) for i in range(6)]
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0, None]
    assert b.recent(105.0) == 5
    # the limit counts the last 60 s: a minute after the first restart there is room again
    assert b.next_delay(160.5) == 8.0   # four restarts still within the window
    assert b.next_delay(170.0) == 0.5   # all of them older than 60 s: start again at 0.5 s


def test_backoff_is_capped_at_max_s():
    b = Backoff(limit=10)
    delays = [b.restart(float(i)) for i in range(8)]
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0, 8.0, 8.0]


def test_a_node_running_quietly_for_the_window_starts_again_at_the_first_delay():
    b = Backoff()
    assert b.restart(0.0) == 0.5
    assert b.restart(10.0) == 1.0
    assert b.restart(75.0) == 0.5     # both earlier restarts are more than 60 s ago


def test_policies_from_the_config_and_the_command_line(tmp_path):
    cfg = load_config(write_graph_config(tmp_path, graph_config(
        tmp_path, launch={"restart": "always", "restart_overrides": {"shadow": "never"}})))
    assert restart_policies(cfg, GRAPH) == dict.fromkeys(GRAPH, "always") | {"shadow": "never"}
    assert restart_policies(cfg, GRAPH, "never") == dict.fromkeys(GRAPH, "never")
    default = load_config(write_graph_config(tmp_path, graph_config(tmp_path)))
    assert restart_policies(default, GRAPH) == dict.fromkeys(GRAPH, "on-failure")


def test_the_schema_knows_every_node_and_policy():
    assert set(Launch.RestartOverrides.model_fields) == set(launcher.NODES)
    assert choices_of(Launch.model_fields["restart"].annotation) == RESTART_POLICIES
    for f in Launch.RestartOverrides.model_fields.values():
        assert choices_of(f.annotation) == RESTART_POLICIES


class _Done(threading.Thread):
    def __init__(self):
        super().__init__(target=lambda: None)
        self.start()
        self.join()


def _supervisor(tmp_path, policy):
    cfg = load_config(write_graph_config(tmp_path, graph_config(tmp_path)))
    out = io.StringIO()
    sup = launcher._Supervisor(cfg["_path"], cfg, GRAPH, out, None,
                               dict.fromkeys(GRAPH, policy), [], Backoff)
    return sup, out


def _exit(sup, name, rc, attempt=1, pid=4242):
    node = sup.nodes[name]
    node.run = NodeRun(name, attempt, pid, time.time(), {})
    node.thread = _Done()
    node.attempt = attempt
    return node, sup.on_exit(node, rc)


def test_the_sixth_death_within_a_minute_stops_the_graph(tmp_path):
    sup, out = _supervisor(tmp_path, "on-failure")
    delays = []
    for attempt in range(1, 6):
        t0 = time.monotonic()
        node, code = _exit(sup, "shadow", -9, attempt)
        assert code is None
        delays.append(round(node.restart_at - t0, 1))
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0]
    node, code = _exit(sup, "shadow", -9, 6)
    assert code == 1
    lines = out.getvalue().splitlines()
    assert lines[0] == ("[launch] shadow died (signal 9): restarting it in 0.5 s (pid 4242, "
                        "attempt 1; restart 1 of at most 5 in 60 s)")
    assert lines[-1] == ("[launch] shadow died (signal 9): stopping the graph (pid 4242, "
                         "attempt 6; it was restarted 5 times in the last 60 s, the limit)")


def test_exit_lines_name_the_node_pid_attempt_and_reason(tmp_path):
    sup, out = _supervisor(tmp_path, "on-failure")
    assert _exit(sup, "bell_test", 0)[1] == 1
    assert _exit(sup, "link_emulator", 2)[1] == 2
    assert _exit(sup, "ephemeris", 0, attempt=3)[1] == 0
    assert out.getvalue().splitlines() == [
        "[launch] bell_test exited (exit code 0): stopping the graph (pid 4242, attempt 1; "
        "restart policy on-failure restarts failures only)",
        "[launch] link_emulator died (exit code 2): stopping the graph (pid 4242, attempt 1; "
        "its configuration was refused (a restart would be refused too))",
        "[launch] ephemeris finished its sim duration: stopping the graph (pid 4242, "
        "attempt 3)"]
    sup, out = _supervisor(tmp_path, "always")
    node, code = _exit(sup, "bell_test", 0)
    assert code is None and node.restart_at is not None
    sup, out = _supervisor(tmp_path, "never")
    assert _exit(sup, "rerun_recorder", -9)[1] == 1
    assert "rerun_recorder died (signal 9): stopping the graph" in out.getvalue()


def test_a_killed_clock_owner_resumes_after_the_sim_time_it_had_reached(tmp_path):
    sup, out = _supervisor(tmp_path, "on-failure")
    node = sup.nodes["ephemeris"]
    node.run = NodeRun("ephemeris", 1, 4242, time.time(), {})
    node.thread = _Done()
    node.attempt = 1
    now = time.monotonic()
    node.run.clock_started_at = now - 12.34      # 123.4 sim s at time scale 10
    node.run.output_closed_at = now
    assert sup.on_exit(node, -9) is None
    assert node.offset_s == 124                  # floor(123.4) + 1


def test_the_resumed_config_keeps_the_orbits_and_the_rest_of_the_duration(tmp_path):
    cfg = load_config(write_graph_config(tmp_path, graph_config(
        tmp_path, constellation={"synthetic": [{"kind": "polar_ring", "n_satellites": 2}]})))
    resumed = resume_config(cfg, 125)
    path = tmp_path / "resumed.yaml"
    path.write_text(yaml.safe_dump(resumed))
    again = load_config(str(path))
    assert again["time"]["start_utc"] == "2026-06-21T00:07:05Z"
    assert again["time"]["duration_s"] == 450.0 - 125
    assert [s["id"] for s in again["ground_stations"]] == ["nyc", "boston"]
    a, b = EphemerisModel.from_config(cfg), EphemerisModel.from_config(again)
    t = utc_to_unix_ns("2026-06-21T00:08:00Z")
    (sa, la), (sb, lb) = a.at_unix_ns(t), b.at_unix_ns(t)
    assert sa.ids == sb.ids and len(sa.ids) == 2
    np.testing.assert_array_equal(sa.position_ecef_m, sb.position_ecef_m)
    assert la.link_ids == lb.link_ids
    np.testing.assert_array_equal(la.range_m, lb.range_m)
    # and the model's sim start is the resumed one
    assert b.start_unix_ns == a.start_unix_ns + 125 * 10**9


def test_a_restarted_recorder_writes_a_new_file():
    assert recording_path("out/bellshadow.rrd", 0) == os.path.abspath("out/bellshadow.rrd")
    assert recording_path("out/bellshadow.rrd", 1) == os.path.abspath("out/bellshadow.1.rrd")
    assert recording_path("/r/x.rrd", 2) == "/r/x.2.rrd"
    assert recording_path("/r/x", 1) == "/r/x.1.rrd"


def test_discovery_is_localhost_unless_the_environment_says_otherwise():
    assert node_env({})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert discovery_range({}) == ("LOCALHOST", "the launcher's default")
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert node_env(env)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert discovery_range(env)[0] == "SUBNET"
    env = {"ROS_LOCALHOST_ONLY": "0"}
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in node_env(env)
    assert discovery_range(env) == ("SUBNET", "ROS_LOCALHOST_ONLY=0 is set")


def test_the_report_says_which_recording_was_cut_short(tmp_path):
    whole, cut = tmp_path / "a.rrd", tmp_path / "a.1.rrd"
    whole.write_bytes(b"RRF2" + b"x" * 100 + b"RRF2FOOT\x01\x00\x00\x00")
    cut.write_bytes(b"RRF2" + b"x" * 100)
    assert rrd_has_footer(str(whole)) and not rrd_has_footer(str(cut))
    runs = [NodeRun("rerun_recorder", 1, 1, 0.0, {}, str(cut), returncode=-9),
            NodeRun("rerun_recorder", 2, 2, 0.0, {}, str(whole), returncode=0)]
    text, finished = recordings_report(runs, started=0.0)
    assert not finished        # the launcher's exit code: 1
    assert f"{cut} (0.0 MB): CUT SHORT: the recorder died (signal 9)" in text
    assert "1 file(s) of this run's recording were not finalised" in text
    assert f"{whole} (0.0 MB): complete" in text
    assert "rrd merge FILE -o FIXED.rrd" in text
    text, finished = recordings_report(runs[1:], started=0.0)
    assert finished and text.splitlines()[1] == f"Recording: {whole} (0.0 MB)"


def test_the_report_lists_every_part_of_a_recording_in_order(tmp_path):
    footer = b"RRF2FOOT\x01\x00\x00\x00"
    first, second, last = (tmp_path / n for n in ("a.rrd", "a.part2.rrd", "a.part10.rrd"))
    for f in (first, second):
        f.write_bytes(b"RRF2" + b"x" * 100 + footer)
    last.write_bytes(b"RRF2" + b"x" * 100)            # the recorder was killed in part 10
    (tmp_path / "a.1.rrd").write_bytes(b"RRF2")       # another run's file, not a part
    runs = [NodeRun("rerun_recorder", 1, 1, 0.0, {}, str(first), returncode=-9)]
    text, _ = recordings_report(runs, started=0.0)
    assert "Recording of this run, in parts (recorder.rrd_part_s):" in text
    assert [line.split(" (")[0].strip() for line in text.splitlines() if line.startswith("  /")] \
        == [str(first), str(second), str(last)]
    assert f"{second} (0.0 MB): complete" in text
    assert f"{last} (0.0 MB): CUT SHORT: the recorder died (signal 9)" in text


# ---------------------------------------------------------------------- the graph, processes

def alive(pid) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


#: What each node logs once it is configured (its start-up line).
READY = {"ephemeris": r"sim start ", "link_emulator": r"share ", "bell_test": r"n_runs ",
         "shadow": r"shadows \[", "rerun_recorder": r"recording to Rerun"}
#: How bell_test counts the outage of a killed link emulator (its windows' sequence went back:
#: the active windows it missed are lost) and its own (a restarted bell_test counts the windows
#: published before the first it heard).
OUTAGE_SEEN = {
    "link_emulator": r"^\[bell_test\] .*ring_00__nyc: (sequence restarted|\d+ window\(s\) lost)",
    "bell_test": r"^\[bell_test\] .*ring_00__nyc: \d+ window\(s\) were published before the "
                 r"first this node heard"}
#: The link emulator first (bell_test, which counts its outage, must still be the first
#: bell_test then), the clock owner last. Only the link emulator's outage is waited for before
#: the next kill: the rest follow as soon as the launcher has restarted the node before, so the
#: kills take a few wall seconds however slow the machine is, and whatever the restarted
#: nodes take to start is checked after them, in a run that goes on from the resumed sim time.
KILL_ORDER = ["link_emulator", "bell_test", "rerun_recorder", "shadow", "ephemeris"]
#: Wall seconds a node may take to log its start-up line: five nodes starting at once import
#: rclpy, numpy and skyfield together, which on a loaded machine (two hogs beside the suite's
#: three workers) took the ephemeris over 60 s. The wait ends at the line.
START_BOUND_S = 180.0


def rrd_store(path):
    from rerun.chunk import RrdReader
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # "RRD file has no footer" for the cut-short one
        return RrdReader(str(path)).stream().collect()


def sim_times(store, entity):
    t = store.reader(index="sim_time", contents=entity).to_arrow_table()
    return sorted(x for x in t.column("sim_time").cast("int64").to_pylist() if x)


def test_every_node_killed_mid_pass_is_restarted_and_the_pass_finishes(tmp_path, launched):
    run = launched(tmp_path, graph_config(tmp_path, time={"start_utc": START,
                                                          "time_scale": 5.0,
                                                          "duration_s": 450.0}))
    for name in GRAPH:
        i, _ = run.wait_line(rf"^\[{name}\] .*{READY[name]}", START_BOUND_S)
        assert i is not None, run.text()
    assert "[launch] ROS discovery range LOCALHOST (ROS_AUTOMATIC_DISCOVERY_RANGE is set)" \
        in run.text()
    # Some 45 sim s into the pass (in view from before the start to after the end): the
    # recorder has written satellites.
    assert run.wait_line(r"^\[ephemeris\] .*sim time \+45 s", 60)[0] is not None, run.text()
    restarted = {}
    for name in KILL_ORDER:
        before = run.pids()
        assert set(before) == set(GRAPH) and alive(before[name]), run.text()
        mark = len(run.lines)
        os.kill(before[name], signal.SIGKILL)
        i, m = run.wait_line(rf"^\[launch\] restarted {name} \(pid (\d+)\), attempt 2", 30,
                             after=mark)
        assert m, run.text()
        assert int(m.group(1)) != before[name]
        restarted[name] = i
        if name == "link_emulator":     # the first bell_test counts its outage: windows lost
            j, _ = run.wait_line(rf"^\[{name}\] .*{READY[name]}", START_BOUND_S, after=i)
            assert j is not None, run.text()
            assert run.wait_line(OUTAGE_SEEN[name], 60, after=i)[0] is not None, run.text()
        now = run.pids()
        for other in GRAPH:
            if other != name:
                assert now[other] == before[other] and alive(now[other]), (other, run.text())
        assert alive(now[name]), run.text()
    for name in KILL_ORDER:              # every restarted node came up ...
        i = restarted[name]
        assert run.wait_line(rf"^\[{name}\] .*{READY[name]}", START_BOUND_S,
                             after=i)[0] is not None, \
            (name, run.text())
    # ... and the restarted bell_test heard windows and counted those it had missed
    assert run.wait_line(OUTAGE_SEEN["bell_test"], 60, after=restarted["bell_test"])[0] \
        is not None, run.text()
    resumed = re.search(r"restarted ephemeris .* sim time resumes at \+(\d+) s", run.text())
    assert resumed, run.text()
    new_file = str(tmp_path / "out" / "graph.1.rrd")
    assert f"restarted rerun_recorder (pid {run.pids()['rerun_recorder']}), attempt 2, after " \
           f"0.5 s: a new recording {new_file}" in run.text()

    # the killed recorder's .rrd was not finalised: said, and the exit code is 1
    assert run.finish(timeout_s=120) == 1, run.text()
    text = run.text()
    assert ended_with_the_run(text), text
    assert "1 file(s) of this run's recording were not finalised (above): the launcher exits " \
           "with code 1." in text, text
    assert len(re.findall(r"^\[launch\] restarted ", text, re.M)) == len(GRAPH), text
    # The clock owner's outage: sim time resumed after the last sample the link emulator had
    # heard (a gap it logs when the launcher's estimate of the dead clock's reach overshot by
    # more than a geometry step), never before it.
    assert not re.search(r"^\[link_emulator\] .*is not after the last", text, re.M), text
    assert "Traceback" not in text and "[FATAL]" not in text, text

    # Two recordings: the killed recorder's (no footer), the restarted one's (complete).
    old_file = str(tmp_path / "out" / "graph.rrd")
    assert re.search(rf"^  {re.escape(old_file)} \([\d.]+ MB\): CUT SHORT: the recorder died "
                     r"\(signal 9\) before writing the footer$", text, re.M), text
    assert re.search(rf"^  {re.escape(new_file)} \([\d.]+ MB\): complete$", text, re.M), text
    assert not rrd_has_footer(old_file) and rrd_has_footer(new_file)
    printed = subprocess.run([rerun_cli(), "rrd", "print", old_file], capture_output=True,
                             text=True, timeout=60)
    assert printed.returncode == 0 and "/world/satellites" in printed.stdout, printed.stderr
    fixed = str(tmp_path / "fixed.rrd")
    merged = subprocess.run([rerun_cli(), "rrd", "merge", old_file, "-o", fixed],
                            capture_output=True, text=True, timeout=60)
    assert merged.returncode == 0 and rrd_has_footer(fixed), merged.stderr
    from rerun.chunk import RrdReader
    start_ns = utc_to_unix_ns(START)
    cut_sats = sim_times(RrdReader(fixed).store().stream().collect(), "/world/satellites")
    assert cut_sats and cut_sats == sim_times(rrd_store(old_file), "/world/satellites")
    store = RrdReader(new_file).store().stream().collect()   # a footer: store() takes it
    sats = sim_times(store, "/world/satellites")
    # The restarted ephemeris carried sim time on to the end of the duration (its last
    # sample, or the one before it when the graph stopped while that one was in flight) ...
    assert start_ns + int(449e9) <= sats[-1] <= start_ns + int(450e9), \
        (sats[-1] - start_ns) / 1e9
    # ... and the restarted link_emulator and bell_test still gave Bell tests after that.
    after = start_ns + int(resumed.group(1)) * 10**9
    assert any(t > after for t in sim_times(store, "/plots/s/ring_00__nyc/mean")), text


def _sigterm_case(tmp_path, launched):
    # Click-level, continuous emulation during the pass: link_emulator is nearly always inside
    # its _step timer when the signal comes (where a KeyboardInterrupt used to land).
    cfg = graph_config(tmp_path, time={"start_utc": "2026-06-21T00:07:00Z"},
                       link_emulator={"click_links": ["ring_00__nyc"], "test_period_s": 0.0})
    run = launched(tmp_path, cfg, "--namespace", "sigterm")
    for name in GRAPH:
        assert run.wait_line(rf"^\[{name}\] .*{READY[name]}", START_BOUND_S)[0] is not None, \
            run.text()
    assert run.wait_line(r"^\[link_emulator\] .*links planned", 30)[0] is not None, run.text()
    assert run.wait_line(r"^\[ephemeris\] .*sim time \+(4|5|6)\d s", 30)[0] is not None
    pids = run.pids()
    run.proc.send_signal(signal.SIGTERM)
    assert run.finish(timeout_s=30) == 0, run.text()
    text = run.text()
    assert "Traceback" not in text and "[FATAL]" not in text, text
    assert "[launch] interrupted: stopping the graph (SIGTERM)" in text
    m = re.search(r"^\[launch\] stopped in [\d.]+ s: (.*)$", text, re.M)
    assert m and m.group(1) == ", ".join(f"{n} exit code 0" for n in GRAPH), text
    gone, still = psutil.wait_procs([psutil.Process(p) for p in pids.values() if alive(p)],
                                    timeout=5)
    assert not still
    rrd = str(tmp_path / "out" / "graph.rrd")
    assert f"Recording: {rrd} (" in text
    from rerun.chunk import RrdReader
    assert rrd_has_footer(rrd)
    assert sim_times(RrdReader(rrd).store().stream().collect(), "/world/satellites")


def test_the_report_says_how_to_view_a_recording_without_a_display(tmp_path, monkeypatch):
    rrd = tmp_path / "a.rrd"
    rrd.write_bytes(b"RRF2" + b"x" * 100 + b"RRF2FOOT\x01\x00\x00\x00")
    runs = [NodeRun("rerun_recorder", 1, 1, 0.0, {}, str(rrd), returncode=0)]
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    text, _ = recordings_report(runs, started=0.0)
    assert f"--serve-web --bind 127.0.0.1 {rrd}" in text and "ssh -L 9090:127.0.0.1:9090" in text
    assert "Open it with" not in text
    monkeypatch.setenv("DISPLAY", ":0")
    text, _ = recordings_report(runs, started=0.0)
    assert text.splitlines()[-1].endswith(f"rerun {rrd}") and "Open it with" in text


def _write_bag(path, n=50):
    """A finished rosbag2 bag (MCAP storage) of ``n`` strings, written with `rosbags`."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_KILTED)
    string = store.types["std_msgs/msg/String"]
    with Writer(str(path), version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/x", "std_msgs/msg/String", typestore=store)
        for i in range(n):
            w.write(c, i, store.serialize_cdr(string(data="x" * 100), "std_msgs/msg/String"))


def test_the_report_says_which_bag_was_not_finalised(tmp_path):
    good, unclosed, cut = tmp_path / "bag", tmp_path / "bag.1", tmp_path / "bag.2"
    for b in (good, unclosed, cut):
        _write_bag(b)
    (unclosed / "metadata.yaml").unlink()                 # killed before it closed the bag
    mcap = next(cut.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])   # the MCAP cut short
    assert bag_problem(str(good)) is None
    assert "no metadata.yaml" in bag_problem(str(unclosed))
    assert "File end magic is invalid" in bag_problem(str(cut))
    assert "does not exist" in bag_problem(str(tmp_path / "nothing"))
    runs = [NodeRun("rerun_recorder", 1, 1, 0.0, {}, None, str(unclosed), returncode=-9),
            NodeRun("rerun_recorder", 2, 2, 0.0, {}, None, str(good), returncode=0)]
    text, finished = recordings_report(runs, started=0.0, rrd=False)
    assert not finished
    assert f"  {unclosed}: NOT FINALISED (no metadata.yaml: the bag was never closed; " \
           "recorder attempt 1: signal 9)" in text, text
    assert f"  {good}: complete" in text
    assert "1 file(s) of this run's recording were not finalised" in text
    text, finished = recordings_report(runs[1:], started=0.0, rrd=False)
    assert finished and f"  {good}: complete" in text and "not finalised" not in text
    runs = [NodeRun("rerun_recorder", 1, 1, 0.0, {}, None, str(cut), returncode=0)]
    text, finished = recordings_report(runs, started=0.0, rrd=False)
    assert not finished and f"  {cut}: NOT FINALISED (unreadable: ReaderError" in text, text


def _killed_recorder_case(tmp_path, launched):
    # A SIGKILL leaves the recorder no moment to close its bag: the launcher restarts it (a new
    # bag, bag.1, closed at the end) and says the first one was not finalised, with code 1.
    bag = tmp_path / "out" / "bag"
    cfg = graph_config(tmp_path, time={"duration_s": 300.0},
                       recorder={"bag_path": str(bag)},
                       launch={"nodes": ["ephemeris", "link_emulator", "bell_test",
                                         "rerun_recorder"]})
    run = launched(tmp_path, cfg, "--namespace", "killed_recorder")
    for name in cfg["launch"]["nodes"]:
        assert run.wait_line(rf"^\[{name}\] .*{READY[name]}", START_BOUND_S)[0] is not None, \
            run.text()
    assert run.wait_line(r"^\[ephemeris\] .*sim time \+60 s", 60)[0] is not None, run.text()
    mark = len(run.lines)
    os.kill(run.pids()["rerun_recorder"], signal.SIGKILL)
    i, _ = run.wait_line(r"^\[launch\] restarted rerun_recorder \(pid \d+\), attempt 2, .* and "
                         rf"a new bag {re.escape(str(bag))}\.1$", 30, after=mark)
    assert i is not None, run.text()
    assert run.finish(timeout_s=120) == 1, run.text()
    text = run.text()
    assert ended_with_the_run(text), text
    assert f"  {bag}: NOT FINALISED (no metadata.yaml: the bag was never closed; recorder " \
           "attempt 1: signal 9)" in text, text
    assert f"  {bag}.1: complete" in text, text
    assert re.search(rf"^  {re.escape(str(tmp_path / 'out' / 'graph.rrd'))} \([\d.]+ MB\): "
                     r"CUT SHORT: the recorder died \(signal 9\)", text, re.M), text
    assert "2 file(s) of this run's recording were not finalised (above): the launcher exits " \
           "with code 1." in text, text
    assert bag_problem(str(bag)) and bag_problem(f"{bag}.1") is None


@pytest.fixture(scope="module")
def side_by_side(tmp_path_factory):
    """The SIGTERM run and the killed-recorder run, started together, each in a namespace of
    its own (one domain, no crosstalk) and driven by a thread of its own: both wait on their
    sim clocks, so together they take the wall time of the longer. Each case's outcome: None,
    or what it raised (its failed assertion)."""
    from rosproc import LaunchRun, run_side_by_side
    cases = {"sigterm": _sigterm_case, "killed_recorder": _killed_recorder_case}
    made = []

    def launched(tmp_path, cfg, *args):
        made.append(LaunchRun(write_graph_config(tmp_path, cfg), *args))
        return made[-1]
    try:
        outcomes = run_side_by_side({key: lambda key=key, case=case: case(
                                        tmp_path_factory.mktemp(key), launched)
                                     for key, case in cases.items()})
    finally:
        for run in made:
            if run.proc.poll() is None:
                run.proc.send_signal(signal.SIGINT)
                run.finish()
    yield outcomes


def test_sigterm_stops_every_node_without_a_traceback(side_by_side):
    if side_by_side["sigterm"] is not None:
        raise side_by_side["sigterm"]


def test_a_recorder_killed_mid_run_leaves_a_bag_the_launcher_reports_unfinished(side_by_side):
    if side_by_side["killed_recorder"] is not None:
        raise side_by_side["killed_recorder"]
