"""``fig:QBER_vs_Bell``: the QBER shadow (QBER < 11 % with NYC) and the Bell violation shadow
(double downlink against NYC, 1 sigma) of one polar 500 km satellite passing close to NYC,
and three QBER-shadow snapshots 225 s apart (10 ms runs, 30 runs, 10 kHz background)."""

from __future__ import annotations

import numpy as np

from ..core.earth.grid import make_grid
from ..core.earth.orbits import Constellation, polar_ring, timescale
from ..core.earth.passes import station_passes
from ..core.earth.stations import GroundStation
from ..core.earth.time import utc_to_unix_ns
from ..core.shadow import ShadowParams, compute_shadow
from .common import (
    BOSTON,
    NYC,
    WASHINGTON_DC,
    Figure,
    Statement,
    caption,
    draw_cells,
    draw_outlines,
    mark_cities,
    pyplot,
    shadow_rrd,
    shadow_stats,
)

NAME = "QBER_vs_Bell"
PAPER_LABEL = "fig:QBER_vs_Bell"
TITLE = "QBER shadow and Bell violation shadow of NYC, and three QBER snapshots"

EPOCH_UTC = "2026-06-21T00:00:00Z"
RAAN_DEG, PHASE_DEG = 197.0, 12.2          # the default config's orbit (overhead NYC ~450 s)
T_ACQ_S = 1e-2
BACKGROUND_HZ = 1e4
#: snapshot offsets from the culmination over NYC, s (the paper: 450 s in all)
OFFSETS_S = (-225.0, 0.0, 225.0)
MODELS = ("paper", "physical")
EXTENT = (-115.0, -35.0, 5.0, 75.0)
SNAP_COLORS = ("tab:blue", "tab:green", "tab:red")


def params(model: str) -> ShadowParams:
    return ShadowParams(key_settings=False, t_acq_s=T_ACQ_S, n_runs=30, n_sigma=1.0,
                        accidental_model=model).with_(background_rate_hz=BACKGROUND_HZ)


def _cell_area(s):
    """Area of each visible cell, km^2 (a lat-lon cell shrinks with cos latitude)."""
    step = np.radians(s.grid.step_deg)
    return (6371.0 ** 2) * step * step * np.cos(np.radians(s.latitude_deg))


def _near_fraction(s, lat, lon, radius_deg=1.5):
    """Passing fraction (by area) of the visible cells within ``radius_deg`` of (lat, lon):
    ~1 inside a solid shadow, well below 1 in its sparse, chance-passing fringe."""
    la1, lo1, la2, lo2 = map(np.radians, (s.latitude_deg, s.longitude_deg, lat, lon))
    c = np.sin(la1) * np.sin(la2) + np.cos(la1) * np.cos(la2) * np.cos(lo1 - lo2)
    near = np.degrees(np.arccos(np.clip(c, -1, 1))) <= radius_deg
    a = _cell_area(s)[near]
    return float((a * s.passed[near]).sum() / a.sum()) if near.any() else 0.0


def _overlap(q, b) -> dict:
    assert np.array_equal(q.cells, b.cells)
    a = _cell_area(q)
    qa, ba = float(a[q.passed].sum()), float(a[b.passed].sum())
    both = float(a[q.passed & b.passed].sum())
    union = float(a[q.passed | b.passed].sum())
    return dict(qber_area_km2=qa, bell_area_km2=ba, both_area_km2=both,
                jaccard=both / union if union else np.nan,
                bell_inside_qber=both / ba if ba else np.nan,
                qber_inside_bell=both / qa if qa else np.nan,
                visible_area_km2=float(a.sum()))


def make(ctx) -> Figure:
    step = 1.0 if ctx.quick else 0.25
    grid = make_grid(step)
    sats = polar_ring(1, 500e3, EPOCH_UTC, raan_deg=RAAN_DEG, phase_deg=PHASE_DEG)
    nyc = GroundStation("nyc", *NYC, background_rate_hz=BACKGROUND_HZ)
    ps = station_passes(sats, nyc, EPOCH_UTC, 3000.0)[0]
    t0_ns = utc_to_unix_ns(EPOCH_UTC)
    t_c = (utc_to_unix_ns(ps.culmination_utc) - t0_ns) / 1e9
    con = Constellation(sats)
    times = [t_c + dt for dt in OFFSETS_S]
    st = con.at(timescale().utc(2026, 6, 21, 0, 0, np.array(times)))
    lat_nyc, lon_nyc = np.radians(NYC)
    shadows, rows = {}, []
    jobs = [(m, i, sc) for m in MODELS for i in range(len(times))
            for sc in ("qber", "double_downlink")]
    for model, i, sc in ctx.bar(jobs, f"{NAME}: shadows"):
        s = compute_shadow(ctx.rng(NAME, model, i, sc), sc, sats[0].id,
                           st.position_ecef_m[0, i], st.velocity_ecef_mps[0, i],
                           t0_ns + int(round(times[i] * 1e9)), grid, params(model),
                           reference=nyc)
        shadows[(model, i, sc)] = s
    # NYC's elevation at each snapshot
    from ..core.earth.geometry import enu_basis, geodetic_to_ecef
    g = np.asarray(geodetic_to_ecef(lat_nyc, lon_nyc, 0.0), float)
    up = np.asarray(enu_basis(lat_nyc, lon_nyc), float)[2]
    dpos = st.position_ecef_m[0] - g
    el_nyc = np.degrees(np.arcsin(dpos @ up / np.linalg.norm(dpos, axis=1)))
    for model in MODELS:
        for i, t in enumerate(times):
            q, b = shadows[(model, i, "qber")], shadows[(model, i, "double_downlink")]
            fq, fb = _near_fraction(q, *NYC), _near_fraction(b, *NYC)
            rows.append(dict(accidental_model=model, t_s=t, offset_s=OFFSETS_S[i],
                             nyc_elevation_deg=float(el_nyc[i]),
                             subsatellite_deg=list(q.subsatellite_deg),
                             nyc_qber_pass_fraction=fq, nyc_bell_pass_fraction=fb,
                             nyc_in_qber_shadow=bool(fq >= 0.8),
                             nyc_in_bell_shadow=bool(fb >= 0.8),
                             qber=shadow_stats(q), bell=shadow_stats(b), **_overlap(q, b)))

    def row(model, i):
        return [r for r in rows if r["accidental_model"] == model][i]

    plt = pyplot()
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(6.0, 10.6))
    cities = {"NYC": NYC, "DC": WASHINGTON_DC, "Boston": BOSTON}
    q, b = shadows[("paper", 1, "qber")], shadows[("paper", 1, "double_downlink")]
    draw_outlines(ax0, EXTENT)
    vis = ~(q.passed | b.passed)
    draw_cells(ax0, q.latitude_deg[vis], q.longitude_deg[vis], color="#e4e4e4",
               grid_step_deg=step, label="visible from the satellite and NYC: both fail")
    m = q.passed & ~b.passed
    draw_cells(ax0, q.latitude_deg[m], q.longitude_deg[m], color="#9cc8ec", grid_step_deg=step,
               label="QBER < 11 % only")
    m = q.passed & b.passed
    draw_cells(ax0, q.latitude_deg[m], q.longitude_deg[m], color="#1f4e9c", grid_step_deg=step,
               label="QBER < 11 % and Bell test passes")
    m = ~q.passed & b.passed
    draw_cells(ax0, q.latitude_deg[m], q.longitude_deg[m], color="#e07b00", grid_step_deg=step,
               label="Bell test passes, QBER >= 11 %")
    mark_cities(ax0, cities)
    ax0.plot(q.subsatellite_deg[1], q.subsatellite_deg[0], "+", color="k", ms=8, zorder=6)
    r1 = row("paper", 1)
    ax0.set_title(f"Top: satellite near NYC (t = {times[1]:.0f} s, NYC at "
                  f"{r1['nyc_elevation_deg']:.0f} deg); Bell shadow inside QBER shadow: "
                  f"{100 * r1['bell_inside_qber']:.0f} %", loc="left")
    ax0.legend(loc="lower left", fontsize=6.5, frameon=True, framealpha=0.9)
    draw_outlines(ax1, EXTENT)
    for i in range(len(times)):
        s = shadows[("paper", i, "qber")]
        r = row("paper", i)
        draw_cells(ax1, s.latitude_deg[s.passed], s.longitude_deg[s.passed],
                   color=SNAP_COLORS[i], grid_step_deg=step, zorder=2 + 0.1 * i,
                   label=f"t = {times[i]:.0f} s ({OFFSETS_S[i]:+.0f} s): "
                         f"{r['qber_area_km2'] / 1e6:.2f} M km^2, NYC at "
                         f"{r['nyc_elevation_deg']:.0f} deg, NYC "
                         f"{'inside' if r['nyc_in_qber_shadow'] else 'outside'}")
        ax1.plot(s.subsatellite_deg[1], s.subsatellite_deg[0], "+", color="k", ms=8, zorder=6)
    mark_cities(ax1, cities)
    ax1.set_title("Bottom: QBER shadows of NYC at three instants 225 s apart", loc="left")
    ax1.legend(loc="lower left", fontsize=6.5, frameon=True, framealpha=0.9,
               title="QBER < 11 % with NYC", title_fontsize=6.5)
    fig.subplots_adjust(hspace=0.18, bottom=0.07, top=0.97)
    caption(fig, f"Double downlink from one polar 500 km satellite (default orbit), NYC the "
                 f"reference: {step:g} deg grid cells; QBER pooled over 30 runs of 10 ms, Bell "
                 "test at 1 sigma (paper accidental model); 10 kHz background and 100 Hz dark "
                 "counts at NYC and every cell. +: sub-satellite points. Overlapping snapshots "
                 "are drawn in time order (later on top).")
    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(times[i], [shadows[("paper", i, "qber")],
                                 shadows[("paper", i, "double_downlink")]])
                     for i in range(len(times))])

    p = [row("paper", i) for i in range(3)]
    ph = [row("physical", i) for i in range(3)]
    areas = [r["qber_area_km2"] for r in p]
    statements = [
        Statement("The Bell violation shadow overlaps considerably with the QBER shadow "
                  "(satellite close to NYC).",
                  f"paper model: {100 * p[1]['bell_inside_qber']:.0f} % of the Bell shadow "
                  f"({p[1]['bell_area_km2'] / 1e6:.2f} M km^2) lies in the QBER shadow "
                  f"({p[1]['qber_area_km2'] / 1e6:.2f} M km^2), which it covers "
                  f"{100 * p[1]['qber_inside_bell']:.0f} %; overlap / union "
                  f"{p[1]['jaccard']:.2f}",
                  bool(p[1]["bell_inside_qber"] > 0.9 and p[1]["jaccard"] > 0.5),
                  "the QBER shadow contains the Bell shadow: QBER < 11 % needs less than "
                  "S_mean - sigma >= 2"),
        Statement("As the shadow moves away from NYC, the QBER shadow becomes smaller.",
                  "QBER-shadow areas " + ", ".join(
                      f"{a / 1e6:.2f} M km^2 (NYC at {r['nyc_elevation_deg']:.0f} deg)"
                      for a, r in zip(areas, p)),
                  bool(areas[1] > 1.2 * max(areas[0], areas[2])),
                  "" if areas[1] > 1.2 * max(areas[0], areas[2]) else
                  "the areas agree within chance: with the bare definition (>= 1 key "
                  "coincidence) cells with a handful of key "
                  "coincidences pass by chance (0 errors), so the shadow stays large and sparse "
                  "far from NYC"),
        Statement("For the top-most (northernmost) snapshot NYC is outside its own QBER "
                  "shadow.",
                  ", ".join(f"{r['offset_s']:+.0f} s: NYC "
                            f"{'inside' if r['nyc_in_qber_shadow'] else 'outside'} (passing "
                            f"fraction within 1.5 deg of NYC {r['nyc_qber_pass_fraction']:.2f})"
                            for r in p),
                  bool(not p[2]["nyc_in_qber_shadow"]),
                  "inside: at least 80 % of the cells within 1.5 deg of NYC pass (a lone "
                  "chance-passing cell in the sparse fringe does not count)"),
        Statement("(not stated) the Bell violation shadow at the outer snapshots",
                  ", ".join(f"{r['offset_s']:+.0f} s: Bell {r['bell_area_km2'] / 1e6:.2f} vs "
                            f"QBER {r['qber_area_km2'] / 1e6:.2f} M km^2" for r in p), None,
                  "far from NYC the reference's own link limits the Bell test more than QBER"),
        Statement("(not stated) the physical accidental model",
                  f"at culmination: Bell {ph[1]['bell_area_km2'] / 1e6:.2f}, QBER "
                  f"{ph[1]['qber_area_km2'] / 1e6:.2f} M km^2, Bell inside QBER "
                  f"{100 * ph[1]['bell_inside_qber']:.0f} %, overlap / union "
                  f"{ph[1]['jaccard']:.2f}; NYC in QBER shadow at "
                  + ", ".join(f"{r['offset_s']:+.0f} s: {r['nyc_qber_pass_fraction']:.2f}"
                              for r in ph) + " (passing fraction near NYC)",
                  None, "docs/physics.md §3.5"),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "QBER shadow (QBER < 11 % with NYC) and Bell violation shadow of NYC when the "
                 "satellite passes close to NYC, and three QBER snapshots 225 s apart.",
                 params=dict(epoch_utc=EPOCH_UTC, raan_deg=RAAN_DEG, phase_deg=PHASE_DEG,
                             altitude_m=500e3, grid_step_deg=step, t_acq_s=T_ACQ_S, n_runs=30,
                             n_sigma=1.0, background_rate_hz=BACKGROUND_HZ,
                             dark_count_rate_hz=100.0, qber_max=0.11,
                             qber_min_key_coincidences=1, snapshot_times_s=times,
                             accidental_models=list(MODELS), reference="nyc",
                             engine="monte_carlo"),
                 data=dict(snapshots=rows, cells={
                     f"{m}_{i}_{sc}": dict(latitude_deg=s.latitude_deg,
                                           longitude_deg=s.longitude_deg, passed=s.passed)
                     for (m, i, sc), s in shadows.items() if m == "paper"}),
                 statements=statements)
    return ctx.save(out, fig, rrd)
