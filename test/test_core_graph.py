"""The state machines of the live graph, without ROS: test assembly, click pairing, link plan,
and the checks of a shadow request."""

import numpy as np
import pytest

from bellshadow_ros.core.earth.stations import GroundStation
from bellshadow_ros.core.graph.assembly import LinkTestAssembly
from bellshadow_ros.core.graph.pairing import ClickPairing
from bellshadow_ros.core.graph.plan import MODE_CLICK, MODE_COUNT, LinkPlanner
from bellshadow_ros.core.shadow import ShadowParams

KEY = ("settings",)


def feed(asm, windows, key=KEY):
    """Add (window index, sequence) pairs; the payload is the window index."""
    return [asm.add(k, s, key, k) for k, s in windows]


def test_assembly_gives_a_test_per_block_of_n_runs():
    from bellshadow_ros.core.graph.schedule import WindowSchedule
    asm = LinkTestAssembly(n_runs=3, schedule=WindowSchedule(0, 1_000_000, 3, 10))
    out = feed(asm, [(0, 0), (1, 1), (2, 2), (10, 3), (11, 4), (12, 5)])
    assert [o.ready for o in out] == [None, None, (0, 1, 2), None, None, (10, 11, 12)]
    assert asm.windows_lost == 0 and asm.windows_unused == 0
    assert not any(o.unpublished for o in out)     # the windows between periods are inactive


def test_assembly_stride_publishes_a_rolling_test():
    asm = LinkTestAssembly(n_runs=3, stride_runs=1)
    out = feed(asm, [(k, k) for k in range(5)])
    assert [o.ready for o in out] == [None, None, (0, 1, 2), (1, 2, 3), (2, 3, 4)]


def test_assembly_sequence_gap_counts_lost_windows_and_restarts_the_test():
    asm = LinkTestAssembly(n_runs=3)
    out = feed(asm, [(0, 0), (1, 1), (5, 5), (6, 6), (7, 7), (8, 8)])
    assert out[2].lost == 3 and asm.windows_lost == 3
    assert out[2].unused == 2                # windows 0 and 1: their test 0-2 is not made
    assert [o.ready for o in out] == [None] * 5 + [(6, 7, 8)]   # on the grid, after the gap
    assert out[-1].unused == 1 and asm.windows_unused == 3     # window 5 (of test 3-5)


def test_windows_published_before_the_first_one_seen_are_counted_as_lost():
    asm = LinkTestAssembly(n_runs=2)
    r = asm.add(40, 7, KEY, 40)                # a restarted (or late) node: 7 windows unseen
    assert r.lost == r.before_start == 7 and asm.windows_lost == 7 and r.ready is None
    assert asm.add(41, 8, KEY, 41).ready == (40, 41)
    assert "larger than its window index" in LinkTestAssembly(2).add(3, 4, KEY, 3).refused
    assert LinkTestAssembly(2).add(5, 0, KEY, 5).lost == 0     # a stream seen from its start


def test_assembly_refuses_a_sequence_that_runs_ahead_of_the_window_index():
    asm = LinkTestAssembly(n_runs=3)
    feed(asm, [(0, 0), (1, 1)])
    r = asm.add(2, 9_000_000_000_000_000_000, KEY, 2)
    assert "jumps further than window 2" in r.refused and asm.windows_lost == 0
    assert asm.add(2, 2, KEY, 2).ready == (0, 1, 2)   # the real window still counts


def test_assembly_refuses_windows_from_the_past_and_sees_restarts():
    asm = LinkTestAssembly(n_runs=2)
    feed(asm, [(15, 10), (16, 11)])
    assert "window from the past" in asm.add(16, 12, KEY, 16).refused
    r = asm.add(17, 0, KEY, 17)              # a later window, a smaller sequence: restarted
    assert r.restarted and not r.lost and r.ready is None and r.unused == 2
    assert asm.add(18, 1, KEY, 18).ready is None       # test 16-17 was cut by the restart
    assert asm.add(19, 2, KEY, 19).ready == (18, 19)


def test_assembly_settings_change_starts_a_new_test():
    asm = LinkTestAssembly(n_runs=2)
    feed(asm, [(0, 0)])
    r = asm.add(1, 1, ("other",), 1)
    assert r.ready is None and r.unused == 1
    assert asm.add(2, 2, ("other",), 2).ready is None
    assert asm.add(3, 3, ("other",), 3).ready == (2, 3)


def test_pairing_pairs_both_ends_of_a_window():
    p = ClickPairing()
    assert p.deliver("a", 3, 0, "a3").pair is None
    got = p.deliver("b", 3, 0, "b3")
    assert got.pair == (3, {"a": "a3", "b": "b3"}) and not p.pending
    p.closed(3)
    assert "already closed" in p.deliver("a", 3, 1, "again").refused


def test_pairing_drops_a_window_whose_other_end_moved_on():
    p = ClickPairing()
    p.deliver("a", 1, 0, "a1")
    p.deliver("b", 2, 0, "b2")               # end b skipped window 1: it will never pair
    got = p.deliver("a", 2, 1, "a2")
    assert got.pair == (2, {"b": "b2", "a": "a2"}) or got.pair[0] == 2
    assert p.deliver("b", 3, 1, "b3").dropped == () and 1 not in p.pending


def test_pairing_memory_is_bounded_and_losses_are_counted():
    p = ClickPairing(max_pending=4)
    dropped = []
    for k in range(10):
        dropped += p.deliver("a", k, k, k).dropped
    assert len(p.pending) == 4 and [k for k, _ in dropped] == list(range(6))
    got = p.deliver("a", 20, 15, 20)
    assert got.lost == 5 and p.lost["a"] == 5
    assert "of this end" in p.deliver("a", 19, 16, 19).refused


def test_pairing_refuses_a_sequence_that_runs_ahead_of_the_window_index():
    p = ClickPairing()
    p.deliver("a", 5, 5, "x")
    assert "jumps further" in p.deliver("a", 6, 10**18, "y").refused
    assert p.lost["a"] == 0 and p.deliver("a", 6, 6, "y").refused == ""


def test_pairing_sees_a_restarted_end():
    p = ClickPairing()
    p.deliver("a", 5, 7, "x")
    got = p.deliver("a", 6, 0, "y")
    assert got.restarted and got.lost == 0


def station(sid, hil=False, angles=(0.0, 45.0, -22.5, 22.5)):
    return GroundStation(sid, 40.0, -74.0, setting_angles_deg=angles, hardware_in_the_loop=hil)


LE = {"satellite_ids": [], "click_links": ["s1__b"], "scenario": "single_downlink",
      "double_downlink_pairs": ["a:b"], "swap_pairs": [], "uplink_stations": []}


def test_planner_plans_once_per_change_and_names_new_links():
    pl = LinkPlanner(LE)
    pl.set_stations({"a": station("a"), "b": station("b")})
    pl.set_satellites(["s1"])
    new, refused = pl.update()
    assert sorted(new) == ["s1__a", "s1__a__b", "s1__b"] and not refused
    assert pl.plan["s1__b"][0].mode == MODE_CLICK and pl.plan["s1__a"][0].mode == MODE_COUNT
    assert pl.update() == ([], [])            # nothing changed: no replan
    pl.set_satellites(["s1", "s2"])
    new, _ = pl.update()
    assert sorted(new) == ["s2__a", "s2__a__b", "s2__b"] and len(pl.plan) == 6


def test_planner_refuses_a_link_whose_settings_cannot_be_made():
    pl = LinkPlanner(LE)
    pl.set_stations({"a": station("a"), "b": station("b", angles=(10.0,))})
    pl.set_satellites(["s1"])
    new, refused = pl.update()
    assert "s1__a" in new and {lid for lid, _ in refused} >= {"s1__b"}


def test_shadow_request_overrides_are_checked_against_the_schema():
    p = ShadowParams()
    q = p.overridden(t_acq_s=5e-3, n_runs=40, dark_count_rate_hz=10.0,
                     accidental_model="paper")
    assert (q.t_acq_s, q.n_runs, q.accidental_model) == (5e-3, 40, "paper")
    assert q.ground.dark_count_rate_hz == q.sat_dark_count_rate_hz == 10.0
    for kw, name in ((dict(t_acq_s=0.0), "t_acq_s"), (dict(n_runs=1), "n_runs"),
                     (dict(swap_probability=1.5), "swap_probability"),
                     (dict(accidental_model="other"), "accidental_model"),
                     (dict(wavelength_m=1e-6), "wavelength_m")):
        with pytest.raises(ValueError) as e:
            p.overridden(**kw)
        assert str(e.value).startswith(name), str(e.value)


def test_sim_clock_scales_wall_time_and_stays_continuous():
    from bellshadow_ros.core.graph.clock import Publications, SimClock
    wall = [100.0]
    clock = SimClock(5_000_000_000, 10.0, wall=lambda: wall[0])
    wall[0] += 1.5
    assert clock.now_ns() == 20_000_000_000
    clock.set_time_scale(2.0)
    assert clock.now_ns() == 20_000_000_000           # no jump at the change
    wall[0] += 1.0
    assert clock.now_ns() == 22_000_000_000
    pubs = Publications(0, max_per_call=4, skip=True)
    assert pubs.due(2_500_000_000, 1_000_000_000) == [0, 1_000_000_000, 2_000_000_000]
    assert pubs.due(9_000_000_000, 1_000_000_000) == [3e9, 4e9, 5e9, 6e9]
    assert pubs.skipped == 3 and pubs.next_ns == 10_000_000_000


def test_input_checks_name_what_is_wrong():
    from bellshadow_ros.core.graph.inputs import (
        HORIZON_S,
        future_problem,
        link_problem,
        merge_stations,
    )
    assert link_problem("s1__nyc", "s1", "nyc") == ""
    assert "end_a 'bad sat'" in link_problem("bad sat__nyc", "bad sat", "nyc")
    assert "is not s1__nyc" in link_problem("s1__boston", "s1", "nyc")
    assert "not in the configured constellation" in link_problem("x__nyc", "x", "nyc", {"s1"})
    now = 10**18
    assert future_problem(now + int(HORIZON_S * 1e9), now) == ""
    assert "after sim time" in future_problem(now + int(HORIZON_S * 1e9) + 1, now, "window")
    assert future_problem(now * 2, 0) == ""            # before sim time starts: believed
    merged, missing = merge_stations({"nyc": "N", "dc": "D"}, {"nyc": "n2", "x": "X"})
    assert merged == {"nyc": "n2", "x": "X", "dc": "D"} and missing == ["dc"]


def test_schedule_counts_active_windows_between_two_indices():
    from bellshadow_ros.core.graph.schedule import WindowSchedule
    periodic = WindowSchedule(0, 1_000_000, n_runs=3, period_windows=10)
    # active: 0 1 2, 10 11 12, 20 21 22, ...
    assert [periodic.active_before(k) for k in (0, 2, 3, 9, 10, 11, 25)] == [0, 2, 3, 3, 3, 4, 9]
    assert periodic.active_between(2, 20) == 3 and periodic.active_between(0, 1) == 0
    assert WindowSchedule(0, 1_000_000, n_runs=3).active_between(5, 9) == 3


def test_assembly_counts_the_windows_of_a_publishers_outage():
    from bellshadow_ros.core.graph.schedule import WindowSchedule
    sched = WindowSchedule(0, 1_000_000, n_runs=3, period_windows=10)
    asm = LinkTestAssembly(n_runs=3, schedule=sched)
    feed(asm, [(0, 0), (1, 1), (2, 2), (10, 3)])
    r = asm.add(30, 0, KEY, 30)               # restarted publisher; blocks 11-12, 20-22 missed
    assert r.restarted and r.lost == 5 and asm.windows_lost == 5


def test_the_start_gate_waits_for_the_nodes_and_matched_readers_then_its_limit():
    from bellshadow_ros.core.graph.clock import StartGate
    t = [0.0]
    gate = StartGate({"/bell_test", "/link_emulator"}, limit_s=10.0, wall=lambda: t[0])
    assert not gate.ready({"/bell_test"}, 1, 1)[0]                 # a node not seen yet
    t[0] = 1.0
    assert not gate.ready({"/bell_test", "/link_emulator"}, 2, 1)[0]   # a reader unmatched
    t[0] = 1.2
    assert not gate.ready({"/bell_test", "/link_emulator"}, 2, 2)[0]   # not stable yet
    t[0] = 1.8
    ready, how = gate.ready({"/bell_test", "/link_emulator"}, 2, 2)
    assert ready and "2 reader(s)" in how
    # nobody comes: the limit opens it, saying who was missing
    late = StartGate({"/shadow"}, limit_s=3.0, wall=lambda: t[0])
    t[0] += 3.0
    ready, how = late.ready(set(), 0, 0)
    assert ready and "nodes /shadow not seen" in how
    # expecting nobody: 2 s at most
    alone = StartGate(set(), limit_s=10.0, wall=lambda: t[0])
    assert alone.limit_s == 2.0
    assert not alone.ready(set(), 0, 0)[0]             # a geometry reader is waited for
    # a graph whose nodes read no geometry (ephemeris and shadow) starts once they are there
    shadow_only = StartGate({"/shadow"}, limit_s=60.0, wall=lambda: t[0])
    assert not shadow_only.ready(set(), 0, 0)[0]
    t[0] += 0.2
    assert not shadow_only.ready({"/shadow"}, 0, 0)[0]       # not stable yet
    t[0] += 0.5
    assert shadow_only.ready({"/shadow"}, 0, 0)[0]


def test_the_start_gate_of_a_sharded_graph_waits_for_every_shard():
    """--shard k/N: a sharded kind counts as present whole or as all N of its shards, not as
    its first shard alone (whose windows would start while the others' first are lost)."""
    from bellshadow_ros.core.graph.clock import StartGate
    t = [0.0]
    gate = StartGate({"/ns/link_emulator", "/ns/bell_test", "/ns/rerun_recorder"}, 60.0,
                     wall=lambda: t[0], shards=2)
    one = {"/ns/link_emulator_shard1of2", "/ns/bell_test_shard1of2", "/ns/rerun_recorder"}
    assert gate.missing(one) == ["/ns/bell_test", "/ns/link_emulator"]
    both = one | {"/ns/link_emulator_shard2of2", "/ns/bell_test_shard2of2"}
    assert gate.missing(both) == []
    # a whole node of a sharded kind (bell_test on one host for all shards) is present too
    assert gate.missing(one | {"/ns/link_emulator_shard2of2", "/ns/bell_test"}) == []
    assert not gate.ready(one, 1, 1)[0]
    t[0] = 1.0
    assert not gate.ready(both, 2, 2)[0]          # every shard there: stable for 0.5 s then
    t[0] = 1.6
    assert gate.ready(both, 2, 2)[0]
    # whole (N = 1): any shard name of a kind counts, as before
    assert StartGate({"/link_emulator"}, 60.0).missing({"/link_emulator_shard1of2"}) == []


@pytest.mark.parametrize("model", ["physical", "paper"])
def test_count_windows_draws_exactly_what_count_window_draws(model):
    from bellshadow_ros.core.graph.link_state import WindowLink
    from bellshadow_ros.core.graph.schedule import WindowSchedule
    from bellshadow_ros.core.graph.window import PhysicsParams, count_window, count_windows
    from bellshadow_ros.core.physics.bell import Settings
    from bellshadow_ros.core.physics.rates import LinkBudget, SwapBudget
    settings = Settings(angles_a_deg=(0.0, 45.0), angles_b_deg=(22.5, -22.5, 67.5))
    p = PhysicsParams(WindowSchedule(0, 1_000_000, n_runs=30), 1e7, 1e-9, model)
    etas = [0.0, 1e-9, 3.3e-3, 0.5, 1.0, 0.123456789]
    wls = [WindowLink(LinkBudget(0.6, e, 200.0, 1e4 + 17 * i), 0.0, 0.0, 0.0, 0.0)
           for i, e in enumerate(etas)]
    ks = list(range(40, 40 + len(wls)))
    for kk, ww in ((ks, wls), (ks[:1], wls[:1]),
                   (ks + [99], wls + [WindowLink(SwapBudget(wls[3].budget, wls[4].budget, 0.9),
                                                 0.0, 0.0, 0.0, 0.0)])):
        got = count_windows(7, "ring_00__nyc", kk, ww, settings, p)
        for k, wl, g in zip(kk, ww, got):
            want = count_window(7, "ring_00__nyc", k, wl, settings, p)
            np.testing.assert_array_equal(g.table, want.table)
            assert g[1:] == want[1:]
