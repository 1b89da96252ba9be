"""Beyond the paper: the sky background following the Sun (config ``background.model: sun``).

The paper takes one background rate per figure, 1 kHz to 100 kHz, without saying when each
applies. With the Sun model every ground end has its night rate (here 1 kHz) with the Sun
18 deg or more below its horizon, the day rate (100 kHz) with the Sun above it, and a
log-linear rate through twilight (Skyfield's Sun). Two views: a single-downlink shadow that
the terminator crosses (a satellite over 0 N 0 E at sunrise there, at the March equinox), and
the NYC-DC double downlink over a day of the default orbit, with the daylight shaded.
"""

from __future__ import annotations

import numpy as np

from ..core.earth.grid import make_grid
from ..core.earth.orbits import Constellation, polar_ring, timescale
from ..core.earth.stations import GroundStation
from ..core.earth.time import utc_to_unix_ns
from ..core.physics.noise import sun_elevation_rad
from ..core.shadow import ShadowParams, compute_shadow, pair_series
from .common import (
    NYC,
    WASHINGTON_DC,
    Figure,
    Statement,
    caption,
    draw_cells,
    draw_outlines,
    overhead,
    pyplot,
    shadow_rrd,
    shadow_stats,
)

NAME = "sun_background"
PAPER_LABEL = None
TITLE = "Sky background following the Sun (beyond the paper)"

NIGHT_HZ, DAY_HZ = 1e3, 1e5
#: Sunrise on the prime meridian at the March equinox: the terminator runs through 0 N 0 E.
SUNRISE_UTC = "2026-03-20T06:00:00Z"
EPOCH = "2026-06-21T00:00:00Z"


def params(model: str, **kw) -> ShadowParams:
    return ShadowParams(key_settings=False, accidental_model="paper", background_model=model,
                        day_background_rate_hz=DAY_HZ, **kw).with_(background_rate_hz=NIGHT_HZ)


def _day_seconds(passed, day, step_s):
    return float(passed.sum() * step_s), float((passed & day).sum() * step_s)


def make(ctx) -> Figure:
    step = 1.0 if ctx.quick else 0.25
    grid = make_grid(step)
    ns = utc_to_unix_ns(SUNRISE_UTC)
    pos, vel = overhead(0.0, 0.0)
    shadows, rows = {}, []
    for model in ctx.bar(("constant", "sun"), "sun_background: shadows"):
        s = compute_shadow(ctx.rng(NAME, "shadow", model), "single_downlink", "polar_500km",
                           pos, vel, ns, grid, params(model, t_acq_s=1e-3))
        shadows[model] = s
        east, west = s.longitude_deg > 2.0, s.longitude_deg < -2.0
        rows.append(dict(background_model=model, east_pass_fraction=s.passed[east].mean(),
                         west_pass_fraction=s.passed[west].mean(), **shadow_stats(s)))
    t_sun = timescale().utc(2026, 3, 20, 6, 0, 0)

    # a day of NYC-DC (the default orbit), 10 ms runs
    dt_s = 30.0 if ctx.quick else 10.0
    tt = np.arange(0.0, 86400.0, dt_s)
    c = Constellation(polar_ring(1, 500e3, EPOCH, raan_deg=197.0, phase_deg=12.2))
    st = c.at(timescale().utc(2026, 6, 21, 0, 0, tt))
    t_ns = utc_to_unix_ns(EPOCH) + (tt * 1e9).astype(np.int64)
    nyc = GroundStation("nyc", *NYC, background_rate_hz=NIGHT_HZ)
    dc = GroundStation("dc", *WASHINGTON_DC, background_rate_hz=NIGHT_HZ)
    series = {}
    for model in ctx.bar(("constant", "sun"), "sun_background: NYC-DC day"):
        series[model] = pair_series(ctx.rng(NAME, "series", model), "double_downlink",
                                    st.position_ecef_m[0], st.velocity_ecef_mps[0], dc,
                                    params(model, t_acq_s=1e-2), station_a=nyc, unix_ns=t_ns)
    sun = series["sun"]
    daylight = (sun["background_a_hz"] >= 0.99 * DAY_HZ) & (sun["background_b_hz"]
                                                             >= 0.99 * DAY_HZ)
    pass_const, pass_const_day = _day_seconds(series["constant"]["passed"], daylight, dt_s)
    pass_sun, pass_sun_day = _day_seconds(sun["passed"], daylight, dt_s)
    visible_day = float((sun["visible"] & daylight).sum() * dt_s)
    visible = float(sun["visible"].sum() * dt_s)
    windows = []          # each common visibility window of the day
    vis = sun["visible"].astype(np.int8)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], vis, [0]])))
    for lo, hi in zip(edges[::2], edges[1::2]):
        if (hi - lo) * dt_s < 60.0:
            continue
        sl = slice(lo, hi)
        windows.append(dict(start_h=tt[lo] / 3600.0, visible_s=(hi - lo) * dt_s,
                            daylight_fraction=float(daylight[sl].mean()),
                            passing_constant_s=float(series["constant"]["passed"][sl].sum()
                                                     * dt_s),
                            passing_sun_s=float(sun["passed"][sl].sum() * dt_s)))

    plt = pyplot()
    fig = plt.figure(figsize=(10.5, 7.2))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.25, 1.0])
    terminator = np.meshgrid(np.linspace(-40, 40, 161), np.linspace(-40, 40, 161))
    el_map = np.degrees(sun_elevation_rad(t_sun, terminator[1], terminator[0]))
    for i, model in enumerate(("constant", "sun")):
        ax = fig.add_subplot(gs[0, i])
        draw_outlines(ax, (-35, 35, -30, 30))
        s = shadows[model]
        draw_cells(ax, s.latitude_deg[~s.passed], s.longitude_deg[~s.passed], color="#cfd8e3",
                   grid_step_deg=step, label="visible, fails")
        draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed], color="#1f4e9c",
                   grid_step_deg=step, label="Bell shadow (1 sigma)")
        cs = ax.contour(terminator[0], terminator[1], el_map, levels=[-18.0, 0.0],
                        colors=["0.4", "darkorange"], linewidths=[0.8, 1.4],
                        linestyles=["--", "-"], zorder=4)
        ax.clabel(cs, fmt={-18.0: "Sun -18 deg", 0.0: "sunrise"}, fontsize=7)
        label = "constant 1 kHz" if model == "constant" else "Sun: 1 kHz night, 100 kHz day"
        ax.set_title(f"{label}: {s.fraction:.3f} of the visibility shadow")
        if i == 0:
            ax.legend(loc="lower left", fontsize=7)
    ax = fig.add_subplot(gs[1, :])
    x = np.arange(len(windows))
    w = 0.38
    ax.bar(x - w / 2, [p["passing_constant_s"] for p in windows], w, color="0.6",
           label="constant 1 kHz")
    ax.bar(x + w / 2, [p["passing_sun_s"] for p in windows], w, color="tab:blue",
           label="Sun model")
    for i, p in enumerate(windows):
        ax.text(i, max(p["passing_constant_s"], p["passing_sun_s"]) + 5,
                f"{100 * p['daylight_fraction']:.0f} % day", ha="center", fontsize=7)
    ax.set_xticks(x, [f"{p['start_h']:.2f} h\n({p['visible_s']:.0f} s up)" for p in windows])
    ax.set_xlabel("common visibility windows of NYC and DC (hours after 2026-06-21 00:00 UTC)")
    ax.set_ylabel("seconds with S_mean - sigma >= 2")
    ax.legend(loc="upper right", fontsize=7)
    caption(fig, f"Top: single-downlink shadows ({step:g} deg cells, 1 ms, 30 runs, 1 sigma, "
                 "paper accidental model) of a 500 km satellite over 0 N 0 E at sunrise there "
                 "(2026-03-20 06:00 UTC); the orange line is the terminator, dashed the end of "
                 "astronomical twilight. Bottom: the NYC-DC double downlink over a day of the "
                 f"default polar orbit, 10 ms runs, a test every {dt_s:g} s: passing seconds "
                 "in each window both stations see the satellite, and the share of it with "
                 "both in daylight (100 kHz under the Sun model). Dark counts 100 Hz.")
    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(0.0, [shadows["constant"]]), (1.0, [shadows["sun"]])])

    c_row, s_row = rows
    statements = [
        Statement("(beyond the paper) The paper's background range, 1 kHz to 100 kHz, spans "
                  "night and day at a station; it does not say which applies when.",
                  f"Sun model: night {NIGHT_HZ:g} Hz below -18 deg, day {DAY_HZ:g} Hz above "
                  "the horizon, log-linear through twilight", None,
                  "docs/physics.md §3.2; config background.model: sun"),
        Statement("(beyond the paper) A shadow the terminator crosses is cut by daylight.",
                  f"passing fraction of the day side (east) {s_row['east_pass_fraction']:.3f} vs "
                  f"twilight side (west) {s_row['west_pass_fraction']:.3f}; constant 1 kHz: "
                  f"{c_row['east_pass_fraction']:.3f} / {c_row['west_pass_fraction']:.3f}",
                  bool(s_row["east_pass_fraction"] < 0.5 * s_row["west_pass_fraction"]
                       and abs(c_row["east_pass_fraction"] - c_row["west_pass_fraction"]) < 0.03),
                  "cells east of the terminator see 100 kHz; west of it twilight raises the "
                  "rate too, so both sides lose against the constant 1 kHz"),
        Statement("(beyond the paper) By day a station pair passes far less than with the "
                  "night's 1 kHz.",
                  f"NYC-DC passes {pass_sun:.0f} s a day under the Sun model ({pass_sun_day:.0f} s "
                  f"of it in daylight), {pass_const:.0f} s with a constant 1 kHz "
                  f"({pass_const_day:.0f} s in what is daylight); the pair sees the satellite "
                  f"{visible:.0f} s, {visible_day:.0f} s of it in daylight",
                  bool(pass_sun_day < 0.25 * max(pass_const_day, 1.0)),
                  "in June this orbit passes the US East Coast at dusk and dawn"),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "Bell shadows and a station pair's day when the sky background follows the "
                 "Sun (1 kHz night, 100 kHz day).",
                 params=dict(grid_step_deg=step, night_background_rate_hz=NIGHT_HZ,
                             day_background_rate_hz=DAY_HZ, snapshot_utc=SUNRISE_UTC,
                             series_start_utc=EPOCH, series_step_s=dt_s,
                             accidental_model="paper", dark_count_rate_hz=100.0,
                             t_acq_s_shadow=1e-3, t_acq_s_series=1e-2, engine="monte_carlo"),
                 data=dict(snapshots=rows, series_hours=tt / 3600.0,
                           margin_constant=series["constant"]["margin"],
                           margin_sun=sun["margin"], daylight=daylight,
                           background_nyc_hz=sun["background_a_hz"],
                           background_dc_hz=sun["background_b_hz"],
                           passing_s=dict(constant=pass_const, constant_in_daylight=pass_const_day,
                                          sun=pass_sun, sun_in_daylight=pass_sun_day),
                           visible_s=visible, visible_in_daylight_s=visible_day,
                           windows=windows),
                 statements=statements)
    return ctx.save(out, fig, rrd)

