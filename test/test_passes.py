"""Passes over stations (Skyfield's find_events) and ``bellshadow check``'s list of them,
against the elevation sampled every second."""

import subprocess
import sys

import numpy as np
import pytest
from skyfield.api import wgs84

from bellshadow_ros.core.earth.orbits import polar_ring, timescale
from bellshadow_ros.core.earth.passes import common_windows, station_passes
from bellshadow_ros.core.earth.stations import GroundStation
from bellshadow_ros.core.earth.time import utc_to_unix_ns

START = "2026-06-21T00:00:00Z"


def RING():  # noqa: N802 - config/default.yaml's satellite: overhead New York City at 450 s
    return polar_ring(1, 500e3, START, raan_deg=197.0, phase_deg=12.2)[0]

NYC = GroundStation("nyc", 40.7128, -74.006)
BOSTON = GroundStation("boston", 42.36, -71.06, elevation_mask_deg=10.0)


def sampled_elevation_deg(sat, station, n_s):
    ts = timescale()
    t = ts.utc(2026, 6, 21, 0, 0, np.arange(n_s + 1, dtype=float))
    where = wgs84.latlon(station.latitude_deg, station.longitude_deg, station.height_m)
    return (sat.to_skyfield(ts) - where).at(t).altaz()[0].degrees


@pytest.mark.parametrize("station", [NYC, BOSTON], ids=["nyc", "boston_10deg_mask"])
def test_a_pass_is_where_the_sampled_elevation_is_above_the_mask(station):
    sat = RING()
    el = sampled_elevation_deg(sat, station, 900)
    (p,) = station_passes([sat], station, START, 900.0)
    up = np.flatnonzero(el >= station.elevation_mask_deg)
    s = lambda utc: (utc_to_unix_ns(utc) - utc_to_unix_ns(START)) / 1e9  # noqa: E731
    assert p.rising and p.setting and p.satellite_id == "ring_00"
    assert up[0] - 1 <= s(p.rise_utc) <= up[0]
    assert up[-1] <= s(p.set_utc) <= up[-1] + 1
    assert abs(s(p.culmination_utc) - np.argmax(el)) <= 1.0
    # the culmination, finely: the sampled maximum's neighbourhood at 1 ms steps
    k = int(np.argmax(el))
    ts = timescale()
    t = ts.utc(2026, 6, 21, 0, 0, np.arange(k - 1.0, k + 1.0, 1e-3))
    where = wgs84.latlon(station.latitude_deg, station.longitude_deg, station.height_m)
    fine = (sat.to_skyfield(ts) - where).at(t).altaz()[0].degrees
    assert p.max_elevation_deg == pytest.approx(fine.max(), abs=2e-3)


def test_a_pass_under_way_at_either_end_of_the_window_is_cut_there():
    sat = RING()
    (p,) = station_passes([sat], NYC, "2026-06-21T00:05:00Z", 300.0)     # inside the pass
    assert not p.rising and not p.setting
    assert p.rise_utc.startswith("2026-06-21T00:05:00") and p.set_utc.startswith(
        "2026-06-21T00:10:00")
    assert p.max_elevation_deg > 80


def test_common_windows_are_the_overlaps_of_one_satellites_passes():
    sat = RING()
    a, b = (station_passes([sat], st, START, 900.0) for st in (NYC, BOSTON))
    ((sat_id, lo, hi),) = common_windows(a, b)
    assert sat_id == "ring_00"
    assert lo == max(a[0].rise_utc, b[0].rise_utc) and hi == min(a[0].set_utc, b[0].set_utc)
    assert common_windows(a, []) == []


def test_check_lists_the_passes_and_the_common_windows(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        "time: {start_utc: '2026-06-21T00:00:00Z', duration_s: 900}\n"
        "constellation: {synthetic: [{kind: polar_ring, n_satellites: 1, raan_deg: 197.0,"
        " phase_deg: 12.2}]}\n"
        "ground_stations:\n"
        "  - {id: nyc, latitude_deg: 40.7128, longitude_deg: -74.006}\n"
        "  - {id: boston, latitude_deg: 42.36, longitude_deg: -71.06}\n"
        "link_emulator: {double_downlink_pairs: ['nyc:boston']}\n")
    r = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "check", str(cfg)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    nyc = [x for x in lines if x.strip().startswith("nyc: ring_00 rises")]
    assert len(nyc) == 1 and "culminates" in nyc[0] and " deg, sets " in nyc[0]
    assert any(x.strip().startswith("nyc:boston: ring_00 2026-06-21T00:0") for x in lines)


# ------------------------------------------------------------------ stations/<id>/passes
def _config_yaml(tmp_path, nodes="[ephemeris]", time_scale=60.0) -> str:
    cfg = tmp_path / "passes.yaml"
    cfg.write_text(
        f"time: {{start_utc: '{START}', duration_s: 900, time_scale: {time_scale}}}\n"
        "constellation: {synthetic: [{kind: polar_ring, n_satellites: 1, raan_deg: 197.0,"
        " phase_deg: 12.2}]}\n"
        "ground_stations:\n"
        "  - {id: nyc, latitude_deg: 40.7128, longitude_deg: -74.006}\n"
        "  - {id: boston, latitude_deg: 42.36, longitude_deg: -71.06, elevation_mask_deg: 10}\n"
        f"launch: {{nodes: {nodes}}}\n")
    return str(cfg)


def _model_passes(tmp_path):
    """From the ephemeris model's own geometry, a sample a sim second: per station, every
    ``(satellite, rise ns, set ns, largest elevation rad)``: rise at the first sample visible,
    set at the first not, as the graph sees its links."""
    from bellshadow_ros.core.config import load_config
    from bellshadow_ros.core.graph.ephemeris import EphemerisModel
    model = EphemerisModel.from_config(load_config(_config_yaml(tmp_path)))
    start = utc_to_unix_ns(START)
    samples = [(start + k * 10**9, model.at_unix_ns(start + k * 10**9)[1]) for k in range(901)]
    want = {}
    for station in ("nyc", "boston"):
        up = None
        for t, links in samples:
            i = links.link_ids.index(f"ring_00__{station}")
            if links.visible[i]:
                up = [t, links.elevation_rad[i]] if up is None else [up[0], max(
                    up[1], links.elevation_rad[i])]
            elif up is not None:
                want.setdefault(station, []).append(("ring_00", up[0], t, float(up[1])))
                up = None
    return samples, want


def test_the_pass_tracker_follows_the_geometry_sample_by_sample(tmp_path):
    """PassTracker over the ephemeris model's geometry: every station at the first sample
    (nothing up), then each pass from the first sample its link is visible in to the first it
    is not, with its largest elevation: exactly the samples'. (Each station has one pass of
    the ring in the 900 s, as Skyfield's find_events has it: station_passes.)"""
    from bellshadow_ros.core.graph.passes import PassTracker
    samples, want = _model_passes(tmp_path)
    tracker, ended, first = PassTracker(), {}, None
    for t, links in samples:
        out = tracker.update(t, links)
        first = out if first is None else first
        for sid, p in out.items():
            ended.setdefault(sid, []).extend(p.ended)
            assert all(r <= t for r in p.rise_ns) and p.stamp_ns == t
    assert set(first) == {"nyc", "boston"}
    assert all(not p.satellite_ids and not p.ended for p in first.values())
    assert ended == want and all(len(v) == 1 for v in want.values()), (ended, want)
    for station in (NYC, BOSTON):
        assert len(station_passes([RING()], station, START, 900.0)) == 1


def test_a_station_reads_its_passes_on_its_passes_topic(probe, tmp_path):
    """`bellshadow launch` (the ephemeris): stations/nyc/passes has the pass under way from its
    rise and its end at the set, exactly the library's (the model's samples)."""
    from rosproc import Inbox, LaunchRun, spin_until

    from bellshadow_msgs.msg import StationPasses
    from bellshadow_ros.nodes import common
    from bellshadow_station import topic_station_passes
    assert topic_station_passes("nyc") == common.topic_station_passes("nyc")    # the kit's
    _, want = _model_passes(tmp_path)
    inbox = Inbox(probe, StationPasses, "/" + common.topic_station_passes("nyc"), common.LATCHED)
    run = LaunchRun(_config_yaml(tmp_path))
    try:
        assert spin_until(probe, lambda: run.proc.poll() is not None, 120.0), run.text()[-2000:]
    finally:
        code = run.finish()
    assert code == 0, run.text()[-3000:]
    rises = [m for m in inbox.msgs if "ring_00" in m.satellite_ids]
    ends = [m for m in inbox.msgs if "ring_00" in m.ended_satellite_ids]
    assert rises and len(ends) == 1, [(m.satellite_ids, m.ended_satellite_ids) for m in inbox.msgs]
    ((sat, rise_ns, set_ns, best),) = want["nyc"]
    assert rises[0].rise_ns[0] == rise_ns
    assert rises[0].header.stamp.sec * 10**9 + rises[0].header.stamp.nanosec == rise_ns
    end = ends[0]
    assert end.header.frame_id == "earth" and end.station_id == "nyc"
    assert (end.ended_rise_ns[0], end.ended_set_ns[0]) == (rise_ns, set_ns)
    assert end.ended_max_elevation_rad[0] == best
