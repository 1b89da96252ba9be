"""The end-of-run summary's arithmetic on hand-made tests (the live check against a recorded
bag is test_rosbag.py's)."""

import json
import math

from bellshadow_ros.core.graph.summary import RunSummary, format_summary, summary_path

T0 = 1782000000 * 10**9


def test_repeats_are_counted_once_and_the_longest_passing_run_is_found(tmp_path):
    s = RunSummary()
    verdicts = [False, True, True, False, True, True, True, False]
    for k, ok in enumerate(verdicts):
        assert s.bell_test("a__b", T0 + k * 10**10, ok, 2.0 + 0.1 * k, 0.05, 1.0,
                           0.04 if k % 2 else math.nan)
    assert not s.bell_test("a__b", T0 + 10**10, True, 9.0, 0.0, 1.0, 0.0)   # a repeat
    s.bell_test("c__d", T0, False, math.nan, math.nan, 1.0, math.nan)
    s.shadow("single_downlink", T0, 1e10)
    s.shadow("single_downlink", T0, 2e10)        # another satellite, same instant
    s.shadow("single_downlink", T0 + 10**10, 2.5e10)
    d = s.to_dict()
    a = d["links"]["a__b"]
    assert (a["tests"], a["passed"], a["longest_passing_run"]) == (8, 5, 3)
    assert a["longest_passing_from_utc"] == "2026-06-21T00:00:40.000Z"
    assert a["longest_passing_to_utc"] == "2026-06-21T00:01:00.000Z"
    assert math.isclose(a["best_margin"], 2.7 - 0.05) and a["mean_qber"] == 0.04
    assert d["links"]["c__d"]["best_margin"] is None and d["links"]["c__d"]["mean_qber"] is None
    sh = d["shadows"]["single_downlink"]
    assert sh == {"snapshots": 2, "peak_area_km2": 3e4, "peak_utc": "2026-06-21T00:00:00.000Z"}
    path = tmp_path / "x.summary.json"
    s.write(str(path))
    assert json.loads(path.read_text()) == d
    text = format_summary(d)
    assert "a__b" in text and "5/8" in text.replace(" ", "") and "3 (00:00:40-00:01:00)" in text
    assert summary_path("out/run.rrd") == "out/run.summary.json"
