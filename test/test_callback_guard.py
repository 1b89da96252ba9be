"""nodes/common/run.CallbackGuard: refusals and a hostile /clock are counted and skipped; a bug
turns the node's diagnostics ERROR naming it, and one that repeats BUG_REPEATS times within
BUG_PERIOD_S ends the node. No ROS graph: a fake logger and clock, real exceptions."""

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

from bellshadow_ros.core.earth.stations import StationError
from bellshadow_ros.nodes.common.diagnostics import ERROR, OK
from bellshadow_ros.nodes.common.run import (
    BUG_PERIOD_S,
    BUG_REPEATS,
    CallbackGuard,
    is_hostile_clock,
)


class Logger:
    def __init__(self):
        self.lines = []

    def error(self, text):
        self.lines.append(("error", text))

    def fatal(self, text):
        self.lines.append(("fatal", text))


class Clock_:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def raised(fn):
    try:
        fn()
    except Exception as e:      # noqa: BLE001 - the exception a callback would raise
        return e
    raise AssertionError("no exception")


def a_bug():
    return {}["missing"]                     # KeyError: the same line every time


def hostile_clock():
    """The exception rclpy's own time source raises for a /clock with negative seconds."""
    from rclpy.time_source import TimeSource
    ts = TimeSource()
    ts._ros_time_is_active = True
    ts.clock_callback(Clock(clock=Time(sec=-1, nanosec=0)))


def guard():
    return CallbackGuard(Logger(), clock=Clock_())


def test_a_negative_clock_is_hostile_input_not_a_bug():
    g = guard()
    e = raised(hostile_clock)
    assert isinstance(e, ValueError) and is_hostile_clock(e)
    for _ in range(10 * BUG_REPEATS):
        assert g.failed(raised(hostile_clock)) is False
    assert g.count == 10 * BUG_REPEATS and not g.bugs
    level, message, values = g.status()
    assert level == OK and values["refused ValueError"] == 10 * BUG_REPEATS
    assert len(g.logger.lines) <= 5          # logged a few times, the rest counted


def test_a_refusal_of_the_project_is_counted_and_never_ends_the_node():
    g = guard()
    for _ in range(3 * BUG_REPEATS):
        assert g.failed(StationError("latitude_deg", "must be in [-90, 90]")) is False
    assert g.refused["StationError"] == 3 * BUG_REPEATS and g.status()[0] == OK


def test_nothing_failed_adds_no_status():
    assert guard().status() is None


def test_one_bug_turns_diagnostics_error_naming_it():
    g = guard()
    assert g.failed(raised(a_bug)) is False
    level, message, values = g.status()
    assert level == ERROR and "KeyError" in message and "test_callback_guard.py" in message
    assert values["skipped_total"] == 1
    assert [k for k in values if k.startswith("bug KeyError")]
    assert g.logger.lines[0][0] == "error" and "KeyError" in g.logger.lines[0][1]


def test_a_repeating_bug_ends_the_node_with_its_traceback_once():
    g = guard()
    ends = []
    for _ in range(BUG_REPEATS):
        ends.append(g.failed(raised(a_bug)))
        g._time.t += BUG_PERIOD_S / (2 * BUG_REPEATS)
    assert ends == [False] * (BUG_REPEATS - 1) + [True]
    fatal = [t for lv, t in g.logger.lines if lv == "fatal"]
    assert len(fatal) == 1 and "Traceback" in fatal[0] and "a_bug" in fatal[0]
    assert len(g.logger.lines) < BUG_REPEATS     # the errors before it were rate-limited


def test_a_bug_spread_thinner_than_the_period_does_not_end_the_node():
    g = guard()
    for _ in range(3 * BUG_REPEATS):
        assert g.failed(raised(a_bug)) is False
        g._time.t += 2 * BUG_PERIOD_S / BUG_REPEATS
    assert g.status()[0] == ERROR               # still reported


def test_different_bugs_are_counted_apart():
    g = guard()

    def other():
        return 1 / 0
    for _ in range(BUG_REPEATS - 1):
        assert g.failed(raised(a_bug)) is False
        assert g.failed(raised(other)) is False
    assert sorted(k.split(" ")[0] for k in g.bugs) == ["KeyError", "ZeroDivisionError"]
    assert all(v == BUG_REPEATS - 1 for v in g.bugs.values())
