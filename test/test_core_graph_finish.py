"""The end of a run without ROS: the clock owner holding sim time back instead of skipping
samples, a producer's finish bounded in wall time, the windows due at the end, and a node's
inputs against its producers' tallies (core/graph/clock.py, finish.py, emulation.py)."""

from __future__ import annotations

from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.clock import Publications, SimClock
from bellshadow_ros.core.graph.emulation import finish_until, windows_left
from bellshadow_ros.core.graph.finish import FINISH_S, InputTally, RunFinish
from bellshadow_ros.core.graph.schedule import schedule_from_config

S = 1_000_000_000


def test_a_late_clock_owner_publishes_every_sample_in_order_and_holds_sim_time_back():
    wall = [0.0]
    clock = SimClock(0, 10.0, wall=lambda: wall[0])
    pubs = Publications(0)                       # skip off: the default
    published, clock_ns = [], []
    for dt in (0.1, 2.0, 0.05, 0.05, 0.05, 0.05):    # a 2 s stall of the wall clock
        wall[0] += dt
        now = clock.now_ns()
        due = pubs.due(now, S, 4)
        if pubs.behind:
            now = clock.hold(max(due[-1], clock_ns[-1] if clock_ns else 0))
        clock_ns.append(now)
        published += due
    assert published == list(range(0, len(published) * S, S))    # none skipped, in order
    assert pubs.skipped == 0
    assert clock_ns == sorted(clock_ns)                            # sim time never goes back
    assert all(stamp <= max(clock_ns) for stamp in published)
    assert clock.held_back_ns > 10 * S                             # it ran slower, and says so
    # the benchmark's option: sim time keeps time_scale, samples skipped and counted
    skipping = Publications(0, skip=True)
    assert skipping.due(20 * S, S, 4) == [0, S, 2 * S, 3 * S] and skipping.skipped == 17


def test_a_hold_never_moves_sim_time_forward():
    wall = [5.0]
    clock = SimClock(100 * S, 1.0, wall=lambda: wall[0])
    wall[0] += 1.0
    assert clock.hold(300 * S) == 101 * S and clock.held_back_ns == 0


def test_the_windows_due_at_the_end_wait_for_the_last_geometry_sample():
    assert finish_until(None, None, S, 5 * S) is None
    assert finish_until(7 * S, None, S, 5 * S) == 5 * S            # the run goes on
    assert finish_until(7 * S, 12 * S, S, 12 * S) is None          # the last sample is queued
    assert finish_until(12 * S, 12 * S, S, 12 * S) == 12 * S
    assert finish_until(int(11.5 * S), int(12.2 * S), S, 0) == int(11.5 * S)


def test_windows_left_counts_the_active_windows_not_emulated():
    cfg = load_config("config/link_graph.yaml")
    schedule = schedule_from_config(cfg)
    end = schedule.epoch_ns + 30 * S
    every = windows_left(schedule, None, end, end, S)
    assert every == 3 * schedule.n_runs                            # 30 s, a test every 10 s
    half = schedule.due(-1, end)[every // 2 - 1]
    assert windows_left(schedule, half, end, end, S) == every - every // 2


def test_a_finish_is_bounded_in_wall_time_and_says_what_was_left():
    wall = [0.0]
    f = RunFinish(42, clock=lambda: wall[0])
    assert not f.over() and f.end_ns == 42 and f.bound_s == FINISH_S
    wall[0] += FINISH_S
    assert f.over()
    assert "7 windows due up to its end were not finished" in f.left_line("windows", 7)


def test_inputs_are_complete_when_every_producer_heard_is_final_and_all_it_sent_came():
    t = InputTally()
    assert t.complete()                                  # no producer heard: nothing to wait for
    assert not t.complete(require=["/ns/link_emulator"])
    t.tally("/ns/link_emulator", False, ["/ns/a", "/ns/b"], [3, 1])
    t.received("/ns/a", 3)
    t.received("/ns/b")
    assert not t.complete()                              # its final tally has not come
    t.tally("/ns/link_emulator", True, ["/ns/a", "/ns/b", "/ns/c"], [5, 1, 2])
    assert t.missing() == 4 and t.missing({"/ns/a"}) == 2 and not t.complete()
    t.tally("/ns/link_emulator", False, ["/ns/a"], [1])  # late, older: ignored
    t.received("/ns/a", 2)
    assert t.complete(topics={"/ns/a", "/ns/b"}) and not t.complete()
    t.received("/ns/c", 2)
    assert t.complete(require=["/ns/link_emulator"])
    t.tally("/ns/link_emulator_shard1of2", False, ["/ns/d"], [1])
    assert not t.complete()                              # a shard heard, not yet final
    t.tally("/ns/link_emulator_shard1of2", True, ["/ns/d"], [0])
    assert t.complete(require=["/ns/link_emulator"])
