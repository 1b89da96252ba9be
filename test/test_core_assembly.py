"""Test assembly on the schedule's grid, without ROS: which windows form a test depends on the
schedule and the sequence numbers only, never on the first window a reader happens to see."""

import numpy as np
import pytest

from bellshadow_ros.core.graph.assembly import LinkTestAssembly
from bellshadow_ros.core.graph.schedule import WindowSchedule

KEY = ("settings",)
CONTINUOUS = WindowSchedule(0, 1_000_000, n_runs=5)
PERIODIC = WindowSchedule(0, 1_000_000, n_runs=5, period_windows=12)


def stream(schedule, n_windows, first=0):
    """(window index, sequence) of a publisher that sends every active window from ``first``."""
    out, k = [], schedule.next_active(first - 1)
    for seq in range(n_windows):
        out.append((k, seq))
        k = schedule.next_active(k)
    return out


def made(asm, windows, key=KEY):
    """The tests made, each as the tuple of its window indices."""
    return [r.ready for r in (asm.add(k, s, key, k) for k, s in windows) if r.ready]


@pytest.mark.parametrize("schedule,stride", [(CONTINUOUS, None), (CONTINUOUS, 2),
                                             (CONTINUOUS, 7), (PERIODIC, None)])
def test_a_late_reader_makes_the_same_tests_from_the_next_grid_point(schedule, stride):
    full = stream(schedule, 200)
    want = made(LinkTestAssembly(5, stride, schedule), full)
    assert want and all(t == tuple(range(t[0], t[0] + 5)) for t in want)
    for late in range(1, 40):                      # the reader hears the stream from here on
        asm = LinkTestAssembly(5, stride, schedule)
        got = made(asm, full[late:])
        assert got == [t for t in want if t[0] >= full[late][0]], late
        assert asm.windows_lost == late            # sequence numbers show what it missed


def test_continuous_tests_are_blocks_of_n_runs_counted_from_window_0():
    got = made(LinkTestAssembly(5, schedule=CONTINUOUS), stream(CONTINUOUS, 40, first=13))
    assert [t[0] for t in got] == [15, 20, 25, 30, 35, 40, 45]
    rolling = made(LinkTestAssembly(5, 2, CONTINUOUS), stream(CONTINUOUS, 12, first=13))
    assert [t[0] for t in rolling] == [14, 16, 18, 20]
    spaced = made(LinkTestAssembly(5, 7, CONTINUOUS), stream(CONTINUOUS, 30))
    assert [t[0] for t in spaced] == [0, 7, 14, 21]


def test_a_link_that_rises_mid_period_waits_for_the_next_period():
    asm = LinkTestAssembly(5, schedule=PERIODIC)
    windows = [(k, s) for s, k in enumerate([2, 3, 4, 12, 13, 14, 15, 16, 24])]
    got = made(asm, windows)
    assert got == [(12, 13, 14, 15, 16)]
    assert asm.windows_unused == 3 and asm.windows_lost == 0    # 2-4: period 0 not made


def test_a_gap_costs_only_the_tests_that_hold_the_lost_windows():
    full = stream(CONTINUOUS, 60)
    want = made(LinkTestAssembly(5, schedule=CONTINUOUS), full)
    asm = LinkTestAssembly(5, schedule=CONTINUOUS)
    got = made(asm, full[:22] + full[23:])     # window 22 lost
    assert got == [t for t in want if 22 not in t]
    assert asm.windows_lost == 1 and asm.windows_unused == 4   # 20, 21, 23, 24


def test_a_publisher_restart_costs_its_outage_and_the_tests_it_cut():
    first = [(k, k) for k in range(0, 23)]
    after = [(k, s) for s, k in enumerate(range(31, 60))]   # restarted: sequence from 0
    asm = LinkTestAssembly(5, schedule=CONTINUOUS)
    got = made(asm, first + after)
    assert [t[0] for t in got] == [0, 5, 10, 15, 35, 40, 45, 50, 55]
    assert asm.windows_lost == 8                   # windows 23-30 of the outage
    assert asm.windows_unused == 3 + 4             # 20-22 and 31-34


def test_a_restarted_reader_rejoins_on_the_grid():
    """A reader down from window 26 to 37 (then a new assembly): the tests of an undisturbed
    reader, less the two its outage cut (periods 24-28 and 36-40)."""
    full = stream(PERIODIC, 80)
    want = made(LinkTestAssembly(5, schedule=PERIODIC), full)
    asm = LinkTestAssembly(5, schedule=PERIODIC)
    part = [w for w in full if w[0] < 26]
    rest = [w for w in full if w[0] >= 38]
    got = made(asm, part) + made(LinkTestAssembly(5, schedule=PERIODIC), rest)
    assert got == [t for t in want if t[-1] < 26 or t[0] >= 38]
    assert len(got) == len(want) - 2


@pytest.mark.parametrize("seed", range(20))
def test_any_pattern_of_losses_restarts_and_late_starts_keeps_the_grid(seed):
    """Random faults: every test made is one of the fault-free run's, and each of those whose
    windows all arrived in one unbroken stretch is made; no received window goes uncounted."""
    rng = np.random.default_rng(seed)
    schedule = [CONTINUOUS, PERIODIC][seed % 2]
    stride = [None, 3][seed // 2 % 2] if schedule is CONTINUOUS else None
    full = stream(schedule, 300)
    want = set(made(LinkTestAssembly(5, stride, schedule), full))
    start = int(rng.integers(0, 30))
    kept, seq_shift, restarts = [], 0, set()
    for k, s in full[start:]:
        u = rng.random()
        if u < 0.03:                         # lost in transport
            continue
        if u < 0.045 and kept:               # the publisher restarted before this window
            seq_shift = s
            restarts.add(k - 0.5)            # nothing before k joins anything from k on
        kept.append((k, s - seq_shift))
    asm = LinkTestAssembly(5, stride, schedule)
    results = [asm.add(k, s, KEY, k) for k, s in kept]
    assert not any(r.refused for r in results)
    got = [r.ready for r in results if r.ready]
    heard = {k for k, _ in kept}
    whole = [t for t in sorted(want) if set(t) <= heard
             and not any(t[0] < b < t[-1] for b in restarts)]
    assert got == whole
    if stride is None:                       # each window in exactly one test
        used = {k for t in got for k in t}
        pending = sum(not h.used[0] for h in asm.runs)   # its test not due yet
        assert len(heard) == len(used) + asm.windows_unused + pending


def hostile_stream(rng, schedule, n, rate=0.004):
    """An emulator's windows with what happens to them, each at ``rate`` a window: gaps
    (lost), restarts (sequence back), skipped active windows (out of sight), settings changes,
    windows from the past."""
    out, key = [], 0
    k, seq = schedule.next_active(int(rng.integers(0, 30)) - 1), int(rng.integers(0, 3))
    for _ in range(n):
        out.append((k, seq, ("s", key)))
        r, seq = rng.random() / rate, seq + 1
        if r < 1:
            for _ in range(int(rng.integers(1, 4))):     # lost windows
                k, seq = schedule.next_active(k), seq + 1
        elif r < 2:
            seq = int(rng.integers(0, 3))                 # restart
        elif r < 3:
            k = schedule.next_active(k)                    # out of sight: not published
        elif r < 4:
            key += 1
        elif r < 5:
            out.append(out[-1])                            # again: from the past, refused
        k = schedule.next_active(k)
    return out


@pytest.mark.parametrize("case", range(40))
def test_windows_added_at_once_make_what_one_by_one_makes(case):
    """add_consecutive of random runs of a hostile stream (falling back to add when it
    declines) gives the tests, the counts of lost and unused windows and the state that add
    one by one gives."""
    rng = np.random.default_rng(case)
    period = int(rng.integers(5, 20))
    schedule = WindowSchedule(0, 1_000_000, n_runs=5, period_windows=period)
    windows = hostile_stream(rng, schedule, 400)
    one, bulk = LinkTestAssembly(5, None, schedule), LinkTestAssembly(5, None, schedule)
    want = []
    for k, s, key in windows:
        r = one.add(k, s, key, k)
        want += [r.ready] if r.ready else []
    got, i, took = [], 0, 0
    while i < len(windows):
        j = min(len(windows), i + int(rng.integers(1, 40)))
        run = windows[i:j]
        keys = {key for _, _, key in run}
        res = bulk.add_consecutive([k for k, _, _ in run], [s for _, s, _ in run],
                                   run[0][2], [k for k, _, _ in run]) \
            if len(keys) == 1 else None
        if res is None:
            for k, s, key in run:
                r = bulk.add(k, s, key, k)
                got += [r.ready] if r.ready else []
        else:
            got += res[0]
            took += len(run)
        i = j
    assert got == want and took > 100
    assert (bulk.windows_lost, bulk.windows_unused, bulk.last_seq, bulk.last_index) == \
        (one.windows_lost, one.windows_unused, one.last_seq, one.last_index)
    assert [(h.index, h.pos, h.run, h.used) for h in bulk.runs] == \
        [(h.index, h.pos, h.run, h.used) for h in one.runs]
