"""The nodes' shared helpers that need no running graph: refusal logging and clipping."""

from bellshadow_ros.nodes.common.diagnostics import ECHO_MAX, LogLimiter, Stats, clip


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def test_a_cause_is_logged_a_few_times_per_period_then_counted():
    now = [0.0]
    limit = LogLimiter(lines=2, period_s=10.0, clock=lambda: now[0])
    assert [limit("c", f"x{i}") for i in range(5)] == ["x0", "x1", None, None, None]
    assert limit("other", "y") == "y"                     # causes are counted apart
    now[0] = 10.0
    assert limit("c", "x5") == "x5 (and 3 more of this cause, not logged)"


def test_refusals_are_counted_all_and_echo_at_most_200_characters():
    log = Logger()
    st = Stats(log)
    for _ in range(10):
        st.refuse("station", "station 'x': setting_angles_deg: " + "0.0, " * 10**5)
    assert st.refused["station"] == 10 and len(log.lines) == 3
    assert all(len(x) < ECHO_MAX + 100 for x in log.lines)
    assert st.values()["refused_total"] == 10
    assert clip("abc", 10) == "abc" and clip("a" * 300).endswith("(300 characters)")
