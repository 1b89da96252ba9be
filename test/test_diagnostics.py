"""/diagnostics tell the truth: the ephemeris reports what it cannot propagate (WARN for some
satellites, ERROR when none is left), names them, and stamps its diagnostics in sim time as
every other node of the graph does."""

from __future__ import annotations

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rosproc import Inbox, NodeProcess, spin_until

from bellshadow_ros.core.earth.time import utc_to_unix_ns
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import time_ns

START_UTC = "2026-06-21T00:00:00Z"


def _tle_line(body: str) -> str:
    """A TLE line with its checksum (digits, and 1 for each minus sign, modulo 10)."""
    total = sum(int(c) if c.isdigit() else (c == "-") for c in body[:68])
    return body[:68] + str(total % 10)


#: A satellite with a large drag term, epoch 1 Jan 2026: it has decayed by June (SGP4 error 6).
DECAYED_TLE = "\n".join([
    "DECAYED",
    _tle_line("1 99999U 26001A   26001.00000000  .00200000  00000-0  20000-2 0  999"),
    _tle_line("2 99999  51.6400 100.0000 0005000 100.0000 260.0000 15.80000000    0"), ""])


def config(tmp_path, with_ring: bool) -> str:
    (tmp_path / "decayed.tle").write_text(DECAYED_TLE)
    cfg = {"time": {"start_utc": START_UTC, "time_scale": 5.0, "duration_s": 600.0},
           "constellation": {"tle_files": ["decayed.tle"], "synthetic": [
               {"kind": "polar_ring", "n_satellites": 1, "altitude_m": 500e3,
                "epoch_utc": START_UTC}] if with_ring else []},
           "launch": {"nodes": ["ephemeris"]}}
    path = tmp_path / f"ephemeris_{int(with_ring)}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def ephemeris_status(probe, path, timeout_s=20.0):
    diags = Inbox(probe, DiagnosticArray, common.TOPIC_DIAGNOSTICS, 10)
    eph = NodeProcess("ephemeris", path)
    try:
        def mine():
            return [(m.header.stamp, s) for m in diags.msgs for s in m.status
                    if s.name.startswith("ephemeris:") and "held at start" not in s.message]
        assert spin_until(probe, lambda: len(mine()) >= 2, timeout_s), eph.output()[-2000:]
        return mine()[-1], eph.output()
    finally:
        eph.stop()


def test_ephemeris_warns_of_a_satellite_it_cannot_propagate_and_stamps_in_sim_time(
        probe, tmp_path):
    (stamp, st), out = ephemeris_status(probe, config(tmp_path, with_ring=True))
    assert st.level == bytes([1]), (st.level, st.message)
    assert "SGP4 cannot propagate 1 of 2 satellites" in st.message and "decayed" in st.message
    values = {kv.key: kv.value for kv in st.values}
    assert values["satellites_not_propagated"] == "1"
    assert "SGP4 cannot propagate 1 of 2 satellites" in out and "decayed" in out
    start = utc_to_unix_ns(START_UTC)
    # sim time (June 2026 and a few sim seconds), not the wall clock
    assert start <= time_ns(stamp) <= start + 600 * 10**9, time_ns(stamp)


def test_ephemeris_reports_error_when_no_satellite_can_be_propagated(probe, tmp_path):
    (_, st), _ = ephemeris_status(probe, config(tmp_path, with_ring=False))
    assert st.level == bytes([2]), (st.level, st.message)
    assert "SGP4 cannot propagate 1 of 1 satellites" in st.message and "decayed" in st.message
