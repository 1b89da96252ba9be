"""Click-level batches (``link_emulator.click_batch_windows``): DetectorClicksBatch and
CoincidenceCountsBatch.

A batch unpacks into exactly the windows that were packed; every field of a batch from the
network is checked (a bad one is refused with a reason naming the field); and the live graph,
each node in its own process, gives the same per-window tables, sequence numbers, losses and
Bell verdicts with 20 windows a message as with one (same seed).
"""

from __future__ import annotations

import array

import numpy as np
import pytest
from linkgraph import LINK, run_pass, write_config

from bellshadow_ros.core.physics.bell import Settings
from bellshadow_ros.nodes.common.windows import (
    check_clicks_batch,
    check_counts_batch,
    clicks_batch_msg,
    clicks_batch_windows,
    counts_batch_msg,
    counts_batch_windows,
    counts_table,
)

EPOCH_NS, T_ACQ_NS = 1_750_000_000_000_000_000, 1_000_000
SETTINGS = Settings(angles_a_deg=(0.0, 45.0), angles_b_deg=(-22.5, 22.5), chsh_a=(0, 1),
                    chsh_b=(0, 1), key_a=(), key_b=())


def start(k):
    return EPOCH_NS + k * T_ACQ_NS


def a_clicks_batch(k0=100, seq0=7, n=4, seed=1):
    rng = np.random.default_rng(seed)
    clicks = []
    for i in range(n):
        m = int(rng.integers(0, 6)) if i != 1 else 0          # one window without clicks
        clicks.append((np.sort(rng.integers(0, T_ACQ_NS * 1000, m)).astype(np.int64),
                       rng.integers(0, 2, m).astype(np.uint8),
                       rng.choice([-1, 1], m).astype(np.int8)))
    ks = list(range(k0, k0 + n))
    return clicks_batch_msg(LINK, "b", "nyc", [start(k) for k in ks],
                            [start(k) + T_ACQ_NS for k in ks], ks,
                            list(range(seq0, seq0 + n)), [2e-3 + 1e-6 * i for i in range(n)],
                            [1e-5] * n, (-22.5, 22.5), clicks), clicks


def check_clicks(m, max_windows=20, max_clicks=1000):
    return check_clicks_batch(m, LINK, "b", 2, T_ACQ_NS, EPOCH_NS, max_clicks, max_windows)


def a_counts_batch(k0=100, seq0=7, n=3):
    rows = [(start(k), start(k) + T_ACQ_NS, k, seq0 + i,
             np.arange(16).reshape(2, 2, 2, 2) + 100 * i, 10 + i, 20 + i, 0.5 * i)
            for i, k in enumerate(range(k0, k0 + n))]
    return counts_batch_msg(LINK, "single_downlink", "click", SETTINGS, rows, 1e-9), rows


def check_counts(m, max_windows=20, max_entries=1000):
    return check_counts_batch(m, LINK, T_ACQ_NS, EPOCH_NS, max_entries, max_windows)


def test_a_clicks_batch_unpacks_into_its_windows():
    m, clicks = a_clicks_batch()
    assert check_clicks(m) == ""
    got = clicks_batch_windows(m)
    assert [w.window_index for w, _ in got] == [100, 101, 102, 103]
    assert [w.sequence for w, _ in got] == [7, 8, 9, 10]
    for i, ((w, arrays), want) in enumerate(zip(got, clicks)):
        assert (w.window_start_ns, w.window_end_ns) == (start(100 + i), start(101 + i))
        assert w.light_time_s == 2e-3 + 1e-6 * i and w.light_time_rate == 1e-5
        for a, b in zip(arrays, want):
            np.testing.assert_array_equal(a, b)
            assert a.dtype == b.dtype


def test_a_counts_batch_unpacks_into_its_windows():
    m, rows = a_counts_batch()
    assert check_counts(m) == ""
    got = counts_batch_windows(m)
    assert len(got) == 3
    for (w, table), r in zip(got, rows):
        assert (w.window_start_ns, w.window_end_ns, w.window_index, w.sequence) == r[:4]
        np.testing.assert_array_equal(table, r[4])
        assert (w.singles_a, w.singles_b, w.accidentals_expected) == r[5:]
        assert w.source == "click" and w.scenario == "single_downlink"


def _set(m, field, values, code):
    setattr(m, field, array.array(code, values))


CLICK_FAULTS = [
    ("link_id", lambda m: setattr(m, "link_id", "ring_00__boston"), "link_id"),
    ("end", lambda m: setattr(m, "end", "a"), "end"),
    ("empty", lambda m: [_set(m, f, [], c) for f, c in (
        ("window_index", "Q"), ("window_start_ns", "q"), ("window_end_ns", "q"),
        ("sequence", "Q"), ("light_time_s", "d"), ("light_time_rate", "d"))],
     "window_index is empty"),
    ("too many windows", lambda m: None, "click_batch_windows=3"),
    ("sequence length", lambda m: _set(m, "sequence", [7, 8, 9], "Q"), "sequence has 3"),
    ("light time length", lambda m: _set(m, "light_time_s", [0.0], "d"), "light_time_s has 1"),
    ("gap in windows", lambda m: _set(m, "window_index", [100, 101, 103, 104], "Q"),
     "window_index not consecutive at entry 2"),
    ("windows back", lambda m: _set(m, "window_index", [100, 101, 100, 101], "Q"),
     "window_index not consecutive"),
    ("sequence gap", lambda m: _set(m, "sequence", [7, 8, 9, 11], "Q"),
     "sequence not consecutive at entry 3"),
    ("huge index", lambda m: _set(m, "window_index", [2**64 - 2, 2**64 - 1, 0, 1], "Q"),
     "window_index"),
    ("start off schedule", lambda m: _set(m, "window_start_ns",
                                          [start(100), start(101), start(102) + 1, start(103)],
                                          "q"), "window_start_ns[2]"),
    ("end", lambda m: _set(m, "window_end_ns", [start(101)] * 4, "q"), "window_end_ns[1]"),
    ("offsets length", lambda m: _set(m, "click_offsets", list(m.click_offsets)[:-1], "I"),
     "click_offsets has 4 entries"),
    ("offsets start", lambda m: _set(m, "click_offsets", [1] + list(m.click_offsets)[1:], "I"),
     "click_offsets[0]"),
    ("offsets back", lambda m: _set(m, "click_offsets",
                                    [0, len(m.time_tags_ps), 0, len(m.time_tags_ps),
                                     len(m.time_tags_ps)], "I"),
     "click_offsets not monotone at entry 2"),
    ("offsets end", lambda m: _set(m, "click_offsets",
                                   list(m.click_offsets)[:-1] + [len(m.time_tags_ps) + 5], "I"),
     "click_offsets[4]"),
    ("array lengths", lambda m: _set(m, "outcome", list(m.outcome)[:-1], "b"),
     "array lengths differ"),
    ("negative tag", lambda m: _set(m, "time_tags_ps", [-1] + list(m.time_tags_ps)[1:], "q"),
     "negative time tag"),
    ("unsorted", lambda m: _set(m, "time_tags_ps",
                                list(m.time_tags_ps)[:-2] + [10**9, 5], "q"),
     "time_tags_ps not sorted in window entry 3"),
    ("setting", lambda m: _set(m, "setting_index", [5] * len(m.setting_index), "B"),
     "setting_index 5 out of range"),
    ("outcome", lambda m: _set(m, "outcome", [0] * len(m.outcome), "b"), "outcome must be"),
    ("light time", lambda m: _set(m, "light_time_s", [0.0, float("nan"), 0.0, 0.0], "d"),
     "light_time_s / light_time_rate must be finite"),
    ("light rate", lambda m: _set(m, "light_time_rate", [0.0, 0.0, 1.5, 0.0], "d"),
     "|light_time_rate| < 1"),
    ("angles", lambda m: setattr(m, "setting_angles_deg", [0.0]), "setting_angles_deg has 1"),
]


@pytest.mark.parametrize("name,spoil,phrase", CLICK_FAULTS, ids=[c[0] for c in CLICK_FAULTS])
def test_every_field_of_a_clicks_batch_is_checked(name, spoil, phrase):
    m, clicks = a_clicks_batch(seed=3)
    assert sum(len(c[0]) for c in clicks) >= 3 and len(clicks[3][0]) >= 2
    spoil(m)
    why = check_clicks(m, max_windows=3 if name == "too many windows" else 20)
    assert phrase in why, why


def test_a_window_with_more_clicks_than_allowed_is_refused_in_a_batch():
    m, clicks = a_clicks_batch(seed=3)
    most = max(len(c[0]) for c in clicks)
    assert check_clicks(m, max_clicks=most) == ""
    assert "more than max_clicks_per_window" in check_clicks(m, max_clicks=most - 1)


def test_a_window_may_start_before_the_previous_one_ends_in_time_tags():
    """Tags are per window (ps since its own start): only within a window must they rise."""
    clicks = [(np.array([5, 900], np.int64), np.array([0, 1], np.uint8),
               np.array([1, -1], np.int8)),
              (np.array([3], np.int64), np.array([0], np.uint8), np.array([1], np.int8))]
    m = clicks_batch_msg(LINK, "b", "nyc", [start(0), start(1)], [start(1), start(2)], [0, 1],
                         [0, 1], [0.0, 0.0], [0.0, 0.0], (-22.5, 22.5), clicks)
    assert check_clicks(m) == ""


COUNTS_FAULTS = [
    ("link_id", lambda m: setattr(m, "link_id", "x"), "link_id"),
    ("too many windows", lambda m: None, "click_batch_windows=2"),
    ("singles length", lambda m: _set(m, "singles_b", [1], "Q"), "singles_b has 1"),
    ("accidentals length", lambda m: _set(m, "accidentals_expected", [], "d"),
     "accidentals_expected has 0"),
    ("gap", lambda m: _set(m, "window_index", [100, 102, 103], "Q"),
     "window_index not consecutive at entry 1"),
    ("sequence", lambda m: _set(m, "sequence", [7, 7, 8], "Q"), "sequence not consecutive"),
    ("start", lambda m: _set(m, "window_start_ns", [start(100), start(100), start(102)], "q"),
     "window_start_ns[1]"),
    ("counts length", lambda m: _set(m, "counts", list(m.counts)[:-1], "I"),
     "counts has 47 entries"),
    ("n settings", lambda m: setattr(m, "n_settings_a", 0), "n_settings_a"),
    ("angles", lambda m: setattr(m, "setting_angles_a_deg", [0.0, float("inf")]),
     "setting angles must be finite"),
    ("chsh", lambda m: _set(m, "chsh_b", [0, 7], "B"), "chsh_a / chsh_b"),
    ("accidentals", lambda m: _set(m, "accidentals_expected", [0.0, float("nan"), 0.0], "d"),
     "accidentals_expected / coincidence_window_s must be finite"),
]


@pytest.mark.parametrize("name,spoil,phrase", COUNTS_FAULTS, ids=[c[0] for c in COUNTS_FAULTS])
def test_every_field_of_a_counts_batch_is_checked(name, spoil, phrase):
    m, _ = a_counts_batch()
    spoil(m)
    why = check_counts(m, max_windows=2 if name == "too many windows" else 20)
    assert phrase in why, why


# ----------------------------------------------------------------------------- live graph
def test_batched_click_graph_gives_the_per_window_graph_results(probe, tmp_path):
    """The same pass with 1 and with 20 windows a message, every node in its own process:
    the same windows, tables, singles, sequence numbers, losses and Bell tests."""
    from rosproc import Inbox

    from bellshadow_msgs.msg import CoincidenceCountsBatch
    from bellshadow_ros.nodes.common import STREAM, topic_counts_batch

    runs = {}
    for n in (1, 20):
        d = tmp_path / f"n{n}"
        d.mkdir()
        extra = {} if n == 1 else {"recorder": {   # the batched run also goes to a bag
            "mode": "save", "rrd_path": str(d / "run.rrd"), "bag_path": str(d / "bag")}}
        path = write_config(d, link_emulator={"test_period_s": 10.0, "click_links": [LINK],
                                              "click_batch_windows": n}, **extra)
        batches = Inbox(probe, CoincidenceCountsBatch, topic_counts_batch(LINK), STREAM)
        counts, tests, _, _ = run_pass(probe, path, ["link_emulator", "coincidence",
                                                     "bell_test"]
                                       + (["rerun_recorder"] if n > 1 else []))
        for inbox in (batches, counts, tests):    # the next run's messages are not this run's
            probe.destroy_subscription(inbox.sub)
        if n == 1:
            assert not batches.msgs
            windows = [(m.window_index, m.sequence, m.window_start_ns, m.window_end_ns,
                        counts_table(m), m.singles_a, m.singles_b, m.accidentals_expected)
                       for m in counts.msgs]
        else:
            assert not counts.msgs and batches.msgs
            # windows travel together: fewer messages than windows, none above 20
            sizes = [len(m.window_index) for m in batches.msgs]
            assert max(sizes) <= 20 and len(batches.msgs) < sum(sizes) / 5, sizes
            windows = [(w.window_index, w.sequence, w.window_start_ns, w.window_end_ns, t,
                        w.singles_a, w.singles_b, w.accidentals_expected)
                       for m in batches.msgs for w, t in counts_batch_windows(m)]
        runs[n] = windows, tests.msgs
    (w1, t1), (w20, t20) = runs[1], runs[20]
    # the probe hears each run from when discovery matched it to the publishers (a loaded
    # machine may match it a few windows later in one run than in the other): compare the
    # windows and tests both runs' probes heard, keyed by window index, never by arrival
    common = sorted({w[0] for w in w1} & {w[0] for w in w20})
    keep = set(common)
    w1, w20 = ([w for w in ws if w[0] in keep] for ws in (w1, w20))
    firsts = {t.first_window_index for t in t1} & {t.first_window_index for t in t20}
    t1, t20 = ([t for t in ts if t.first_window_index in firsts] for ts in (t1, t20))
    n, n_tests = len(common), len(firsts)
    assert n > 500 and n_tests > 20, (len(runs[1][0]), len(runs[20][0]), n, n_tests)
    assert [w[:4] for w in w1] == [w[:4] for w in w20]          # windows and sequences
    seqs = [w[1] for w in w1]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))     # nothing lost
    for a, b in zip(w1, w20):
        np.testing.assert_array_equal(a[4], b[4], err_msg=f"window {a[0]}")
        assert a[5:] == b[5:], a[0]

    def verdicts(tests):
        return [(t.first_window_index, t.last_window_index, t.first_sequence, t.last_sequence,
                 t.n_runs, t.n_undefined_runs, list(t.s_per_run), t.s_mean, t.s_sigma,
                 t.passed, t.qber, t.n_key, t.windows_lost, t.source) for t in tests]
    np.testing.assert_equal(verdicts(t1), verdicts(t20))      # NaN (undefined S) == NaN
    assert any(t.passed for t in t20) and not all(t.passed for t in t20)

    # the bag holds the batches: both ends' clicks and the counts, window for window as sent
    from test_rosbag import read_bag
    by_topic, _ = read_bag(str(tmp_path / "n20" / "bag"))
    sent = {w[0] for w in w20}
    for topic in (f"/links/{LINK}/counts_batch", f"/links/{LINK}/clicks_batch/a",
                  f"/links/{LINK}/clicks_batch/b"):
        assert by_topic.get(topic), (topic, sorted(by_topic))
    bagged = [k for m in by_topic[f"/links/{LINK}/counts_batch"] for k in m.window_index]
    assert len(bagged) == len(set(bagged))
    assert len(sent & set(bagged)) > 0.8 * len(sent), (len(sent & set(bagged)), len(sent))
