"""The live link graph as separate processes over a synthetic overhead pass of New York City.

ephemeris, link_emulator, (coincidence) and bell_test each run in their own process; this
process listens. Verdicts pass near zenith and fail near the horizon at the paper's noise
levels, and every window the graph publishes equals the library's replay of that window
(same seed, same (link id, window index))."""

from __future__ import annotations

import numpy as np
from linkgraph import LINK, run_pass, write_config
from rosproc import Inbox, NodeProcess, spin_until

from bellshadow_msgs.msg import BellTest, CoincidenceCounts
from bellshadow_ros.core.physics.bell import bell_test
from bellshadow_ros.nodes.common import STREAM, topic_bell, topic_counts
from bellshadow_ros.nodes.common.convert import time_ns
from bellshadow_ros.nodes.common.windows import counts_table


def check_verdicts(tests, lib, need_low=True):
    msgs = tests.msgs if hasattr(tests, "msgs") else tests
    by_elev = [(lib.elevation_deg(LINK, t.window_start_ns), t) for t in msgs]
    high = [t for e, t in by_elev if e >= 60.0]
    low = [t for e, t in by_elev if e <= 8.0]
    assert high and (low or not need_low), [round(e, 1) for e, _ in by_elev]
    assert all(t.passed for t in high), [(t.s_mean, t.s_sigma) for t in high]
    assert not any(t.passed for t in low), [(t.s_mean, t.s_sigma) for t in low]
    for t in high:
        assert t.n_runs == 30 and t.n_undefined_runs == 0 and t.s_mean > 2.4
        assert 0.0 <= t.qber < 0.11 and t.n_key > 0


def check_tests_equal_library(tests, counts, lib, table_of):
    """Every test equals the library's Bell test of its windows: the tables this probe heard,
    and ``table_of(link, k)`` (the library's window) for any it did not (a probe matched late
    on a loaded machine, or rediscovering a restarted node), so which tests are checked never
    depends on the probe's timing."""
    by_index = {m.window_index: counts_table(m) for m in counts.msgs}
    _, settings = lib.spec(LINK)
    assert tests.msgs
    for t in tests.msgs:
        tables = [by_index[k] if k in by_index else table_of(LINK, k).table
                  for k in range(t.first_window_index, t.last_window_index + 1)]
        res = bell_test(np.stack(tables), settings, 1.0, 1e-3)
        np.testing.assert_array_equal(np.asarray(t.s_per_run), res.s,
                                      err_msg=f"test of windows {t.first_window_index}..")
        assert t.passed == bool(res.passed)


def test_count_mode_pass_matches_library(probe, tmp_path):
    path = write_config(tmp_path, time={"time_scale": 50.0})
    counts, tests, lib, _ = run_pass(probe, path, ["link_emulator", "bell_test"])
    assert len(counts.msgs) > 500 and len(tests.msgs) > 20
    # per-window results equal the library's, window by window
    seqs = [m.sequence for m in counts.msgs]
    gaps = [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), gaps
    for m in counts.msgs[:: max(1, len(counts.msgs) // 300)]:
        ref = lib.count_table(LINK, m.window_index)
        np.testing.assert_array_equal(counts_table(m), ref.table,
                                      err_msg=f"window {m.window_index}")
        assert (m.singles_a, m.singles_b) == (ref.singles_a, ref.singles_b)
        assert m.source == "count" and m.scenario == "single_downlink"
    check_tests_equal_library(tests, counts, lib, lib.count_table)
    check_verdicts(tests, lib)


def test_click_mode_pass_matches_library(probe, tmp_path):
    path = write_config(tmp_path, link_emulator={"test_period_s": 10.0, "click_links": [LINK]})
    counts, tests, lib, _ = run_pass(probe, path, ["link_emulator", "coincidence", "bell_test"])
    assert len(counts.msgs) > 500 and len(tests.msgs) > 20
    seqs = [m.sequence for m in counts.msgs]
    gaps = [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), gaps
    for m in counts.msgs[:: max(1, len(counts.msgs) // 150)]:
        ref = lib.click_table(LINK, m.window_index)
        np.testing.assert_array_equal(counts_table(m), ref.table,
                                      err_msg=f"window {m.window_index}")
        assert (m.singles_a, m.singles_b) == (int(ref.singles_a.sum()), int(ref.singles_b.sum()))
        assert m.source == "click"
    check_tests_equal_library(tests, counts, lib, lib.click_table)
    check_verdicts(tests, lib)


def test_coincidence_killed_and_restarted_reports_the_gap(probe, tmp_path):
    # slower sim time: a restarted node takes a few wall seconds to import, discover and plan
    path = write_config(tmp_path, link_emulator={"test_period_s": 10.0, "click_links": [LINK]},
                        time={"start_utc": "2026-06-21T00:01:00Z", "time_scale": 30.0})
    restarted = {}

    def kill_and_restart(procs, node, clock, lib):
        t_kill = lib.model.start_unix_ns + int(200e9)   # rising, well before the zenith
        assert spin_until(node, lambda: clock.msgs and time_ns(clock.msgs[-1].clock) >= t_kill,
                          30.0)
        procs["coincidence"].kill9()
        restarted["at_ns"] = time_ns(clock.msgs[-1].clock)
        procs["coincidence"] = NodeProcess("coincidence", path)

    counts, tests, lib, procs = run_pass(probe, path, ["link_emulator", "coincidence", "bell_test"],
                                         during=kill_and_restart)
    seqs = [m.sequence for m in counts.msgs]
    gaps = [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
    assert len(gaps) == 1 and gaps[0][1] - gaps[0][0] > 1, gaps
    lost = gaps[0][1] - gaps[0][0] - 1
    before = [t for t in tests.msgs if t.last_sequence <= gaps[0][0]]
    after = [t for t in tests.msgs if t.first_sequence >= gaps[0][1]]
    assert before and after, (gaps, [(t.first_sequence, t.last_sequence) for t in tests.msgs])
    assert all(t.windows_lost == 0 for t in before)
    # bell_test reports the gap it saw (this probe and bell_test each rediscover the restarted
    # node on their own, so their gaps differ by a few windows)
    reported = {t.windows_lost for t in after}
    assert len(reported) == 1 and min(reported) > 0, (lost, reported)
    assert after[0].first_sequence >= before[-1].last_sequence + min(reported) + 1
    # no test spans the gap (every test's runs are consecutive windows), and the windows after
    # the restart are the library's
    assert all(t.last_sequence - t.first_sequence == t.n_runs - 1 for t in tests.msgs)
    assert all(t.windows_lost in (0, min(reported)) for t in tests.msgs)
    later = [m for m in counts.msgs if m.sequence >= gaps[0][1]]
    for m in later[:: max(1, len(later) // 60)]:
        np.testing.assert_array_equal(counts_table(m), lib.click_table(LINK, m.window_index).table)
    # tests around the gap may hold windows this probe missed while rediscovering the node:
    # those windows are the library's
    check_tests_equal_library(tests, counts, lib, lib.click_table)
    check_verdicts(after, lib, need_low=False)


def test_all_four_scenarios_on_the_live_graph_match_the_library(probe, tmp_path):
    """Single downlink, single uplink, double downlink and two downlinks + swap, each set per
    link group in the config, run side by side; every window equals the library's."""
    stations = [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006},
                {"id": "boston", "latitude_deg": 42.3601, "longitude_deg": -71.0589},
                {"id": "washington_dc", "latitude_deg": 38.9072, "longitude_deg": -77.0369}]
    links = {"ring_00__nyc": "single_downlink", "ring_00__boston": "single_uplink",
             "ring_00__nyc__boston": "double_downlink", "ring_00__nyc__washington_dc": "swap"}
    path = write_config(tmp_path, ground_stations=stations, time={"time_scale": 30.0},
                        link_emulator={
        "test_period_s": 10.0, "uplink_stations": ["boston"],
        "double_downlink_pairs": ["nyc:boston"], "swap_pairs": ["nyc:washington_dc"],
        "swap_probability": 0.9, "click_links": ["ring_00__nyc__boston"]})
    click = {"ring_00__nyc__boston"}      # the double downlink at click level, the rest counts
    inboxes = {lid: (Inbox(probe, CoincidenceCounts, topic_counts(lid), STREAM),
                     Inbox(probe, BellTest, topic_bell(lid), STREAM)) for lid in links}
    _, _, lib, _ = run_pass(probe, path, ["link_emulator", "coincidence", "bell_test"])
    for lid, scenario in links.items():
        counts, tests = inboxes[lid]
        assert len(counts.msgs) > 100 and tests.msgs, lid
        assert {m.scenario for m in counts.msgs} == {scenario}
        assert {m.source for m in counts.msgs} == {"click" if lid in click else "count"}
        for m in counts.msgs[:: max(1, len(counts.msgs) // 40)]:
            if lid in click:
                ref = lib.click_table(lid, m.window_index)
                np.testing.assert_array_equal(counts_table(m), ref.table, err_msg=lid)
                continue
            ref = lib.count_table(lid, m.window_index)
            np.testing.assert_array_equal(counts_table(m), ref.table, err_msg=lid)
            assert (m.singles_a, m.singles_b) == (ref.singles_a, ref.singles_b), (
                lid, m.window_index, lib.window_link(lib.spec(lid)[0], m.window_index),
                lib.bracket_stamps(m.window_start_ns))
        by_index = {m.window_index: counts_table(m) for m in counts.msgs}
        _, settings = lib.spec(lid)
        for t in tests.msgs:
            idx = range(t.first_window_index, t.last_window_index + 1)
            if all(k in by_index for k in idx):
                res = bell_test(np.stack([by_index[k] for k in idx]), settings, 1.0, 1e-3)
                np.testing.assert_array_equal(np.asarray(t.s_per_run), res.s)
    # near the zenith the single downlink passes (the double downlink's stations pick from four
    # angles each, so its CHSH pairs get 1/16 of ~50 coincidences a run: too few to pass at 1 ms)
    for lid in ("ring_00__nyc",):
        near = [t for t in inboxes[lid][1].msgs
                if abs(t.window_start_ns - lib.model.start_unix_ns - 420e9) < 40e9]
        assert near and all(t.passed for t in near), lid
