"""``fig:single_shadow``: single-downlink Bell shadows of a polar 500 km satellite overhead
three points of the prime meridian (1 ms runs, 30 runs, 1 sigma, 10 kHz background at the
ground, 1 kHz dark counts at the satellite's detectors, 1e7 pairs/s)."""

from __future__ import annotations

import numpy as np

from ..core.earth.grid import make_grid
from ..core.shadow import ShadowParams, compute_shadow
from .common import (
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

NAME = "single_shadow"
PAPER_LABEL = "fig:single_shadow"
TITLE = "Single-downlink Bell shadows along the prime meridian"

#: Sub-satellite latitudes of the three snapshots, deg (on the prime meridian).
LATITUDES_DEG = (-40.0, 0.0, 40.0)


def params(accidental_model: str = "paper") -> ShadowParams:
    """The paper's setting of this figure."""
    return ShadowParams(key_settings=False, t_acq_s=1e-3, n_runs=30, n_sigma=1.0,
                        sat_dark_count_rate_hz=1e3,
                        accidental_model=accidental_model).with_(background_rate_hz=1e4)


def make(ctx) -> Figure:
    step = 1.0 if ctx.quick else 0.25
    grid = make_grid(step)
    shadows, rows = {}, []
    for model in ctx.bar(("paper", "physical"), "single_shadow: accidental models"):
        p = params(model)
        for lat in LATITUDES_DEG:
            pos, vel = overhead(lat, 0.0)
            s = compute_shadow(ctx.rng(NAME, model, lat), "single_downlink", "polar_500km",
                               pos, vel, 0, grid, p)
            shadows[(model, lat)] = s
            rows.append(dict(accidental_model=model, subsatellite_latitude_deg=lat,
                             **shadow_stats(s)))

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.2, 6.0))
    draw_outlines(ax, (-45, 45, -75, 75))
    for lat in LATITUDES_DEG:
        s = shadows[("paper", lat)]
        draw_cells(ax, s.latitude_deg[~s.passed], s.longitude_deg[~s.passed], color="#b9d7ee",
                   grid_step_deg=step, label="visibility shadow" if lat == 0 else None)
        draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed], color="#1f4e9c",
                   grid_step_deg=step, label="Bell shadow (1 sigma)" if lat == 0 else None)
        ax.plot(0.0, lat, "+", color="k", ms=6, zorder=6)
    ax.legend(loc="lower left", frameon=True)
    ax.set_title("Single downlink, polar 500 km, t_acq = 1 ms, 30 runs, 1 sigma")
    caption(fig, f"Points: {step:g} deg grid cells; dark: the Bell test passes at 1 sigma "
                 "(paper accidental model), light: visible but fails. Background 10 kHz at "
                 "the ground, dark counts 1 kHz at the satellite, 100 Hz at the ground, "
                 "1e7 pairs/s. +: sub-satellite points.")
    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(i * 600.0, [shadows[("paper", lat)]])
                     for i, lat in enumerate(LATITUDES_DEG)])

    paper = [r for r in rows if r["accidental_model"] == "paper"]
    phys = [r for r in rows if r["accidental_model"] == "physical"]
    fr = np.array([r["fraction"] for r in paper])
    fr_phys = [r["fraction"] for r in phys]
    edge = np.array([r["edge_density"] for r in paper])
    areas = np.array([r["shadow_area_km2"] for r in paper])
    statements = [
        Statement("Bell violation shadows are smaller than the visibility shadows.",
                  f"shadow / visibility area {', '.join(f'{f:.2f}' for f in fr)} at "
                  f"{', '.join(f'{la:+.0f}' for la in LATITUDES_DEG)} deg latitude",
                  bool((fr < 1).all() and (fr > 0).all())),
        Statement("The shadow is sparse at its edge, an effect of finite statistics.",
                  f"passing area fraction of the outer annulus (0.8-1 of the shadow radius): "
                  f"{', '.join(f'{e:.2f}' for e in edge)}",
                  bool((edge < 0.95).all()),
                  "each cell runs its own 30-run test: near the edge a cell passes by chance"),
        Statement("The three snapshots (satellite over 40 S, the equator, 40 N) look alike.",
                  f"Bell-shadow areas {', '.join(f'{a:,.0f}' for a in areas)} km^2 "
                  f"(spread {100 * np.ptp(areas) / areas.mean():.1f} %)",
                  bool(np.ptp(areas) / areas.mean() < 0.15),
                  "the same geometry under the satellite; only the grid's sampling differs"),
        Statement("(not stated) the shadow in the physical accidental model",
                  f"fractions {', '.join(f'{f:.2f}' for f in fr_phys)} (physical) vs "
                  f"{', '.join(f'{f:.2f}' for f in fr)} (paper)", None,
                  "docs/physics.md §3.5: the two accidental models scale noise differently"),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "Single-downlink Bell shadows (dark) inside visibility shadows (light) of a "
                 "polar 500 km satellite overhead three points of the prime meridian.",
                 params=dict(grid_step_deg=step, t_acq_s=1e-3, n_runs=30, n_sigma=1.0,
                             background_rate_hz=1e4, sat_dark_count_rate_hz=1e3,
                             dark_count_rate_hz=100.0, source_rate_hz=1e7, altitude_m=500e3,
                             subsatellite_latitudes_deg=list(LATITUDES_DEG),
                             accidental_models=["paper", "physical"], engine="monte_carlo"),
                 data=dict(snapshots=rows, cells={
                     f"{m}_{lat:+.0f}": dict(latitude_deg=s.latitude_deg,
                                             longitude_deg=s.longitude_deg,
                                             passed=s.passed)
                     for (m, lat), s in shadows.items() if m == "paper"}),
                 statements=statements)
    return ctx.save(out, fig, rrd)
