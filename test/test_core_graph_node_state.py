"""The link emulator's and the recorder's state without ROS (core.graph.emulation and
core.graph.recording): the wait for a new link's reader, sequence numbers and the window
tally, click batches, unusable geometry rows, the bag's drain at the stop (with a real bag,
viz.bag.BagLog, written by rosbags), its totals and lines, the recorder's counters and the
link plan it follows."""

import numpy as np
import pytest

from bellshadow_ros.core.earth.stations import GroundStation
from bellshadow_ros.core.graph.emulation import (
    ClickBatches,
    ReaderWait,
    WindowLedger,
    unusable_links,
)
from bellshadow_ros.core.graph.recording import (
    BAG_IDLE_FINAL_S,
    BAG_IDLE_S,
    PlanFollower,
    RecorderStats,
    bag_stop_line,
    bag_values,
    drain_over,
    window_totals,
)


class FakeClock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


# ----------------------------------------------------------------------------- reader wait
def test_a_new_topic_waits_for_its_consumer_then_goes():
    clock = FakeClock()
    w = ReaderWait(2.0, clock=clock)
    w.add("links/x/counts")
    warned, reads = [], {"links/x/counts": False}
    args = (lambda t: True, lambda t: True, lambda t: reads[t],
            lambda kind, t: warned.append((kind, t)))
    assert w.waiting(*args)
    clock.t += 1.0
    assert w.waiting(*args)
    reads["links/x/counts"] = True
    assert not w.waiting(*args)
    assert warned == [] and w.new_topics == {}


def test_a_topic_nobody_reads_is_waited_for_at_most_wait_s_and_warned_once():
    clock = FakeClock()
    w = ReaderWait(2.0, clock=clock)
    w.add("t")
    warned = []
    args = (lambda t: True, lambda t: True, lambda t: False,
            lambda kind, t: warned.append((kind, t)))
    clock.t += 2.0                 # not more than wait_s yet: still waiting
    assert w.waiting(*args)
    clock.t += 0.01
    assert not w.waiting(*args)
    assert not w.waiting(*args)
    assert warned == [("window", "t")]


def test_a_topic_that_lost_its_publisher_no_longer_waits_and_is_not_warned():
    clock = FakeClock()
    w = ReaderWait(2.0, clock=clock)
    w.add("gone")
    warned = []
    assert not w.waiting(lambda t: True, lambda t: False, lambda t: False,
                         lambda kind, t: warned.append(t))
    assert warned == []


def test_the_downstream_topic_is_waited_for_once_and_first():
    clock = FakeClock()
    w = ReaderWait(2.0, clock=clock)
    w.add("clicks")
    w.add_downstream("counts")
    asked, warned = [], []

    def consumer(t):
        asked.append(t)
        return True
    args = (lambda t: False, lambda t: True, consumer, lambda kind, t: warned.append((kind, t)))
    assert w.waiting(*args)
    assert asked == []             # the window topics wait behind the downstream one
    clock.t += 2.5
    w.add("clicks2")               # a topic of the same plan, new: its consumer is asked
    assert not w.waiting(*args)
    assert warned == [("downstream", "counts"), ("window", "clicks")]
    assert asked == ["clicks2"]
    w.add_downstream("counts")     # planned again: waited for once only
    assert w.downstream == {"counts": None}


# ----------------------------------------------------------------------------- ledger
def test_sequence_numbers_count_per_link_and_end_and_links_that_left_are_forgotten():
    ledger = WindowLedger()
    assert [ledger.next_seq("l1", "a") for _ in range(3)] == [0, 1, 2]
    assert ledger.next_seq("l1", "counts") == 0
    assert ledger.next_seq("l2", "a") == 0
    ledger.forget_links({"l2": None})
    assert ledger.next_seq("l1", "a") == 0
    assert ledger.next_seq("l2", "a") == 1


def test_the_tally_sums_windows_per_topic_and_names_them_sorted():
    ledger = WindowLedger()
    ledger.published("/links/b/counts", 1)
    ledger.published("/links/a/clicks_batch/a", 8)
    ledger.published("/links/b/counts", 1)
    assert ledger.columns() == (["/links/a/clicks_batch/a", "/links/b/counts"], [8, 2])


def test_the_stop_line_says_what_was_not_acknowledged():
    ledger = WindowLedger()
    ledger.published("/x", 5)
    ledger.published("/y", 2)
    assert ledger.stop_line(True, 0, 4.0, 8.0) == "published 7 windows on 2 topics"
    assert ledger.stop_line(False, 3, 4.0, 8.0) == (
        "published 7 windows on 2 topics; the final tally was not acknowledged by every reader "
        "within 8 s; 3 window topics not acknowledged by every reader within 4 s")


# ----------------------------------------------------------------------------- batches
def test_click_windows_go_in_batches_of_consecutive_windows():
    b = ClickBatches(3)
    key = ("l", "a")
    assert b.add(key, (10, "x")) == []
    assert b.add(key, (11, "y")) == []
    assert b.add(key, (12, "z")) == [[(10, "x"), (11, "y"), (12, "z")]]
    assert b.add(key, (13, "p")) == []
    # a gap: the held batch goes first, the new window starts the next one
    assert b.add(key, (20, "q")) == [[(13, "p")]]
    assert b.add(("l", "b"), (20, "r")) == []
    assert b.drain() == [(key, [(20, "q")]), (("l", "b"), [(20, "r")])]
    assert b.drain() == []


def test_a_batch_of_one_window_goes_at_once():
    b = ClickBatches(1)
    assert b.add("k", (5,)) == [[(5,)]]
    assert b.drain() == []


# ----------------------------------------------------------------------------- geometry rows
def test_rows_not_finite_or_with_eta_outside_0_1_are_unusable_for_known_links():
    values = np.array([[1.0, 2.0], [np.nan, 1.0], [1.0, 1.0], [1.0, np.inf], [1.0, 1.0]])
    eta = np.array([0.5, 0.5, 1.5, 0.1, -0.1])
    ids = ["a", "b", "c", "d", "e"]
    samples = {"a": 0, "b": 0, "c": 0, "e": 0}      # d: not the share's
    assert unusable_links(values, eta, ids, samples) == ["b", "c", "e"]
    assert unusable_links(values[:1], eta[:1], ids[:1], samples) == []


# ----------------------------------------------------------------------------- bag drain
def test_the_drain_ends_at_its_deadline_whatever_else():
    never = pytest.fail
    assert drain_over(10.0, 9.99, 10.0, "periodic", never)
    assert not drain_over(10.0, 10.0, 10.0, "periodic", never)


def test_an_idle_drain_ends_without_tallies_but_not_while_a_final_tally_is_missing():
    never = pytest.fail        # all_heard is asked only once every tally is final
    heard = 10.0
    assert not drain_over(heard + BAG_IDLE_S * 0.5, 20.0, heard, "none", never)
    assert drain_over(heard + BAG_IDLE_S * 1.5, 20.0, heard, "none", never)
    # an emulator's tally heard, its final one not yet: idleness does not end the drain
    assert not drain_over(heard + 5.0, 20.0, heard, "periodic", never)


def test_with_every_final_tally_the_drain_ends_when_all_is_heard_or_after_a_longer_idle():
    heard = 10.0
    assert drain_over(heard, 20.0, heard, "final", lambda: True)
    between = heard + (BAG_IDLE_S + BAG_IDLE_FINAL_S) / 2
    assert not drain_over(between, 20.0, heard, "final", lambda: False)
    assert drain_over(heard + BAG_IDLE_FINAL_S * 1.5, 20.0, heard, "final", lambda: False)


def _counts_cdr(bag, seq, stamp_ns):
    """A CoincidenceCounts message of window ``seq``, serialised by rosbags (CDR)."""
    store = bag.typestore
    Msg = store.types["bellshadow_msgs/msg/CoincidenceCounts"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    u8, f8 = np.zeros(0, np.uint8), np.zeros(0, np.float64)
    m = Msg(header=Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                          frame_id=""),
            link_id="s1__a", scenario="single_downlink", source="count",
            window_start_ns=seq, window_end_ns=seq + 1, window_index=seq, sequence=seq,
            n_settings_a=1, n_settings_b=1, setting_angles_a_deg=f8, setting_angles_b_deg=f8,
            chsh_a=u8, chsh_b=u8, key_a=u8, key_b=u8, counts=np.zeros(4, np.uint32),
            singles_a=0, singles_b=0, accidentals_expected=0.0, coincidence_window_s=1e-9)
    return bytes(store.serialize_cdr(m, "bellshadow_msgs/msg/CoincidenceCounts"))


def test_a_real_bag_drains_until_the_final_tally_and_every_window_it_counts(tmp_path):
    from bellshadow_ros.viz.bag import BagLog

    bag = BagLog(str(tmp_path / "bag"), fallback_ns=1)
    topic = "/links/s1__a/counts"
    bag.add_topic(topic, "bellshadow_msgs/msg/CoincidenceCounts")
    assert bag.tally_state == "none"
    bag.tally("/link_emulator", 7, False, [topic], [2])
    assert bag.tally_state == "periodic"
    heard = 50.0
    assert not drain_over(heard + 10 * BAG_IDLE_S, 60.0, heard, bag.tally_state, bag.all_heard)
    bag.tally("/link_emulator", 7, True, [topic], [3])
    bag.tally("/link_emulator", 7, False, [topic], [2])      # older: the final one stays
    assert bag.tally_state == "final" and not bag.all_heard()
    for seq in range(3):
        assert bag.offer(topic, _counts_cdr(bag, seq, 10**9 + seq))
    assert bag.all_heard()
    assert drain_over(heard, 60.0, heard, bag.tally_state, bag.all_heard)
    values = bag_values(bag)
    assert values["bag_tally"] == "final" and values["bag_windows_published"] == 3
    bag.close(timeout_s=5.0)
    windows = bag.window_counts()
    assert window_totals(windows) == {"published": 3, "recorded": 3, "dropped": 0,
                                      "unheard": 0, "overflow": 0}
    assert bag_stop_line(bag.path, bag.count, windows, bag.tally_state, 0.25) == (
        f"bag {bag.path}: 3 messages; of 3 windows published (every emulator's final tally), "
        "3 recorded, 0 dropped; finished 0.2 s after the stop")


def test_a_tallied_window_never_heard_is_dropped_and_named(tmp_path):
    from bellshadow_ros.viz.bag import BagLog

    bag = BagLog(str(tmp_path / "bag"))
    topic = "/links/s1__a/counts"
    bag.add_topic(topic, "bellshadow_msgs/msg/CoincidenceCounts")
    bag.tally("/link_emulator", 7, False, [topic], [4])
    assert bag.offer(topic, _counts_cdr(bag, 0, 10**9))
    values = bag_values(bag)
    assert values["bag_windows_unheard"] == 3 and values["bag_windows_dropped"] == 0
    bag.close(timeout_s=5.0)
    values = bag_values(bag)
    assert values["bag_windows_dropped"] == 3 and values[f"bag_dropped {topic}"] == 3
    assert "of 4 windows published (an emulator's final tally missing: its last periodic " \
           "one), 1 recorded, 3 dropped" in bag_stop_line(
               bag.path, bag.count, bag.window_counts(), bag.tally_state, 1.0)


# ----------------------------------------------------------------------------- counters
def test_recorder_counters_count_messages_errors_lags_and_busy_time_per_period():
    clock = FakeClock(0.0)
    st = RecorderStats(clock=clock)
    st.handled(0.1, 2.0, "/a")
    st.handled(0.1, None)                  # state, not a timed stream: no lag
    st.handled(0.2, 4.0, "/b")
    st.error("/c: ValueError: bad")
    clock.t = 2.0
    assert st.counts == {"messages": 3, "errors": 1}
    assert st.last_error == "/c: ValueError: bad"
    assert st.period_values() == {"logged_lag_mean_s": "3.000", "logged_lag_max_s": "4.000",
                                  "logged_lag_max_topic": "/b", "busy_fraction": "0.200"}
    clock.t = 3.0
    assert st.period_values() == {"logged_lag_mean_s": "nan", "logged_lag_max_s": "nan",
                                  "logged_lag_max_topic": "", "busy_fraction": "0.000"}


# ----------------------------------------------------------------------------- link plan
LE = {"satellite_ids": [], "click_links": [], "scenario": "single_downlink",
      "double_downlink_pairs": [], "swap_pairs": [], "uplink_stations": []}


def test_the_recorder_follows_the_plan_only_when_satellites_or_stations_change():
    pf = PlanFollower(LE)
    st = [GroundStation("a", 40.0, -74.0), GroundStation("b", 10.0, 20.0)]
    specs, error = pf.update(["s2__a", "s1__a", "s1__b", "bad id!__a"], st)
    assert error == "" and pf.satellites == ["s1", "s2"]
    assert sorted(s.link_id for s in specs) == ["s1__a", "s1__b", "s2__a", "s2__b"]
    assert pf.update(["s1__b", "s2__a"], st) == (None, "")
    hil = [st[0], GroundStation("b", 10.0, 20.0, hardware_in_the_loop=True)]
    specs, _ = pf.update(["s1__b", "s2__a"], hil)
    assert {s.link_id: s.mode for s in specs}["s1__b"] == "click"
    # a sample of the visible links only: the satellites it covers stay in the plan
    assert pf.update(["s1__b"], hil, ["s1", "s2"]) == (None, "")
    specs, _ = pf.update([], hil, ["s1", "s2", "s3", "bad id!"])
    assert pf.satellites == ["s1", "s2", "s3"] and len(specs) == 6


def test_a_plan_the_emulators_would_refuse_is_empty_with_its_reason():
    pf = PlanFollower(dict(LE, scenario="double_downlink", double_downlink_pairs=["a:a"]))
    specs, error = pf.update(["s1__a"], [GroundStation("a", 40.0, -74.0)])
    assert specs == [] and error == ("link plan: link_emulator.double_downlink_pairs[0]: 'a:a' "
                                     "must be two different station ids 'a:b'"), error


def test_the_clock_owners_start_is_when_it_logged_it_not_when_the_launcher_read_it():
    from bellshadow_ros.core.graph.supervision import logged_at
    line = "[INFO] [1798084221.500000000] [ephemeris]: 1 satellites, sim start 2026-06-21T00:05:00Z"
    # read 2.5 s late (a loaded machine): the start is 2.5 s before now
    assert logged_at(line, 100.0, 1798084224.0) == 100.0 - 2.5
    assert logged_at("sim start, no stamp", 100.0, 1798084224.0) == 100.0
    assert logged_at(line, 100.0, 1798084200.0) == 100.0       # a stamp ahead of now: now


def test_the_clock_owners_start_is_the_unix_time_its_start_line_gives():
    from bellshadow_ros.core.graph.clock import CLOCK_STARTED_MARK, SimClock
    from bellshadow_ros.core.graph.supervision import clock_started_at
    clock = SimClock(0, 10.0, wall=lambda: 5.0, unix=lambda: 1798084220.25)
    # logged 1.25 s after the clock started (its timers and services made in between), read
    # 2.5 s after that: the start is 3.75 s before now
    line = ("[INFO] [1798084221.500000000] [ephemeris]: 1 satellites, sim start "
            f"2026-06-21T00:05:00Z, time scale 10 (at once), {CLOCK_STARTED_MARK}"
            f"{clock.started_unix_s:.6f} s")
    assert clock_started_at(line, 100.0, 1798084224.0) == pytest.approx(100.0 - 3.75)
    # an older node's line without it: the log stamp
    assert clock_started_at(line.split(", sim clock")[0], 100.0, 1798084224.0) == 100.0 - 2.5
