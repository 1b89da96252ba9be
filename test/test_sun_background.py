"""The Sun-driven sky background (config ``background.model: sun``, docs/physics.md §3.2):
in the shadows (every grid cell and the reference under the Sun at the instant), in pass
series, and in the live graph, where the emulator's windows equal the library's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from linkgraph import LINK, run_pass, write_config

from bellshadow_ros.core.earth.grid import make_grid
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale
from bellshadow_ros.core.earth.stations import GroundStation
from bellshadow_ros.core.earth.time import utc_to_unix_ns
from bellshadow_ros.core.physics.noise import sun_direction_ecef, sun_elevation_rad
from bellshadow_ros.core.shadow import ShadowParams, compute_shadow, pair_series
from bellshadow_ros.core.shadow.budget import sun_backgrounds
from bellshadow_ros.nodes.common.windows import counts_table
from bellshadow_ros.repro.common import overhead

#: Sunrise on the prime meridian at the equinox: the terminator runs through 0 N 0 E.
EQUINOX_SUNRISE_NS = utc_to_unix_ns("2026-03-20T06:00:00Z")


def sun_params(**kw):
    return ShadowParams(key_settings=False, accidental_model="paper", background_model="sun",
                        day_background_rate_hz=1e5, **kw).with_(background_rate_hz=1e3)


def test_cell_backgrounds_follow_the_sun_elevation():
    g = make_grid(2.0)
    p = replace(sun_params(), sun_direction_ecef=tuple(sun_direction_ecef(EQUINOX_SUNRISE_NS)))
    bg, _ = sun_backgrounds(p, g.up)
    el = np.degrees(sun_elevation_rad(timescale().utc(2026, 3, 20, 6, 0, 0), g.latitude_deg,
                                      g.longitude_deg))
    assert np.allclose(bg[el > 0.5, 0], 1e5) and np.allclose(bg[el < -18.5, 0], 1e3)
    twilight = (el > -17.5) & (el < -0.5)
    assert ((bg[twilight, 0] > 1e3) & (bg[twilight, 0] < 1e5)).all()


@pytest.mark.parametrize("engine", ["monte_carlo", "tabulated"])
def test_the_day_side_of_a_shadow_shrinks(engine):
    """Satellite over 0 N 0 E at sunrise there: the cells east of it are in daylight (1e5 Hz),
    those west in twilight (between 1e3 and 1e5 Hz); with a constant 1e3 Hz both halves are
    alike."""
    g = make_grid(1.0)
    pos, vel = overhead(0.0, 0.0)
    out = {}
    for model in ("constant", "sun"):
        p = replace(sun_params(engine=engine), background_model=model)
        s = compute_shadow(np.random.default_rng(3), "single_downlink", "s", pos, vel,
                           EQUINOX_SUNRISE_NS, g, p)
        east = s.longitude_deg > 2.0
        west = s.longitude_deg < -2.0
        out[model] = (s.passed[east].mean(), s.passed[west].mean())
    (ce, cw), (se, sw) = out["constant"], out["sun"]
    assert abs(ce - cw) < 0.02
    # east: daylight; west: twilight (the Sun less than 18 deg below), brighter than night
    assert se < 0.5 * sw and sw < cw - 0.02, out


def test_a_double_downlink_day_under_the_sun():
    """NYC-DC under the default polar orbit over 24 h, 10 ms, paper model, 1 kHz night and
    100 kHz day (the orbit's passes over the US East Coast come at dusk in June): with both
    stations in daylight the pair passes far less than with a constant 1 kHz, only near the
    zenith."""
    c = Constellation(polar_ring(1, 500e3, "2026-06-21T00:00:00Z", raan_deg=197.0,
                                 phase_deg=12.2))
    tt = np.arange(0.0, 86400.0, 10.0)
    st = c.at(timescale().utc(2026, 6, 21, 0, 0, tt))
    ns = utc_to_unix_ns("2026-06-21T00:00:00Z") + (tt * 1e9).astype(np.int64)
    nyc = GroundStation("nyc", 40.7128, -74.0060, background_rate_hz=1e3)
    dc = GroundStation("dc", 38.9072, -77.0369, background_rate_hz=1e3)
    res = {}
    for model in ("constant", "sun"):
        p = ShadowParams(key_settings=False, t_acq_s=1e-2, accidental_model="paper",
                         background_model=model,
                         day_background_rate_hz=1e5)
        res[model] = pair_series(np.random.default_rng(1), "double_downlink",
                                 st.position_ecef_m[0], st.velocity_ecef_mps[0], dc, p,
                                 station_a=nyc, unix_ns=ns)
    sun, const = res["sun"], res["constant"]
    bg_a, bg_b = sun["background_a_hz"], sun["background_b_hz"]
    day = (bg_a >= 0.99e5) & (bg_b >= 0.99e5)
    assert (const["passed"] & day).sum() > 10
    assert (sun["passed"] & day).sum() < 0.25 * (const["passed"] & day).sum()
    assert sun["passed"].any()      # near the zenith a test still passes by day
    with pytest.raises(ValueError, match="unix_ns"):
        pair_series(np.random.default_rng(1), "double_downlink", st.position_ecef_m[0][:3],
                    st.velocity_ecef_mps[0][:3], dc, p, station_a=nyc)


def test_the_live_graph_under_the_sun_equals_the_library(probe, tmp_path):
    """Count-mode pass over NYC at dusk (00:01-00:09 UTC on 21 June, the Sun a few degrees up
    in New York): the emulator's background follows the Sun, and every window equals the
    library's replay with the same SunBackgrounds."""
    path = write_config(tmp_path, time={"time_scale": 50.0},
                        background={"model": "sun", "day_rate_hz": 3e5})
    counts, tests, lib, _ = run_pass(probe, path, ["link_emulator", "bell_test"])
    assert lib.sun is not None and len(counts.msgs) > 500
    bg = lib.sun.at(counts.msgs[0].window_start_ns, lib.stations)["nyc"]
    assert 1e4 < bg <= 3e5          # dusk: above the 1e4 night rate
    for m in counts.msgs[:: max(1, len(counts.msgs) // 200)]:
        ref = lib.count_table(LINK, m.window_index)
        np.testing.assert_array_equal(counts_table(m), ref.table,
                                      err_msg=f"window {m.window_index}")
    # the constant model's windows differ (more noise under the Sun: more accidentals)
    from linkgraph import Library
    (tmp_path / "constant").mkdir()
    const = Library(write_config(tmp_path / "constant", time={"time_scale": 50.0}))
    differ = sum(not np.array_equal(counts_table(m),
                                    const.count_table(LINK, m.window_index).table)
                 for m in counts.msgs[::50])
    assert differ > 0


def test_the_sun_background_reproduction(quick_reproduction):
    """`bellshadow reproduce sun_background --quick` (in `reproduce all --quick`, conftest):
    its files, and its numbers: the day side of the shadow is cut, and the station pair
    passes far less by day."""
    from bellshadow_ros import repro
    fig = repro.load_figure(str(quick_reproduction), "sun_background")
    assert (quick_reproduction / "sun_background.png").stat().st_size > 10_000
    assert (quick_reproduction / "sun_background.rrd").exists()
    const, sun = fig.data["snapshots"]
    assert const["background_model"] == "constant" and sun["background_model"] == "sun"
    assert sun["east_pass_fraction"] < 0.5 * sun["west_pass_fraction"]
    assert abs(const["east_pass_fraction"] - const["west_pass_fraction"]) < 0.03
    assert sun["fraction"] < const["fraction"]
    p = fig.data["passing_s"]
    assert p["constant_in_daylight"] > 100
    assert p["sun_in_daylight"] < 0.25 * p["constant_in_daylight"]
    assert len(fig.data["windows"]) >= 3
