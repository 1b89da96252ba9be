"""``fig:q_net_compare_constellation``: a ring of 10 equally spaced satellites in one polar
orbit at 500 km.  Double downlinks (10 ms memories, each satellite its own shadow) against
single downlinks joined by inter-satellite swaps (1 ms, p_sw = 0.9, space-space entanglement
deterministic), 10 kHz background and 100 Hz dark counts; the constellation shadow in both
of its readings (docs/physics.md §5.5): ``connectivity`` (the cell and the reference each
pass a single downlink with satellites joined by space links) and ``swap_test`` (also the
end-to-end swap test with p_sw^(hops + 1))."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core.earth.grid import make_grid
from ..core.earth.orbits import Constellation, polar_ring, timescale
from ..core.shadow import ShadowParams, compute_shadows
from .common import (
    Figure,
    Statement,
    caption,
    draw_cells,
    draw_outlines,
    pyplot,
    shadow_rrd,
    shadow_stats,
)

NAME = "q_net_compare_constellation"
PAPER_LABEL = "fig:q_net_compare_constellation"
TITLE = "A 10-satellite polar ring: double downlinks versus inter-satellite swaps"

N_SAT = 10
ALTITUDE_M = 500e3
EPOCH = "2026-06-21T00:00:00Z"
READINGS = ("connectivity", "swap_test")
MODELS = ("physical", "paper")
P_SW = 0.9
WORLD = (-180, 180, -90, 90)


def single_params(reading: str, accidental_model: str = "physical") -> ShadowParams:
    """Single downlinks joined by swaps: 1 ms, 10 kHz background, 100 Hz dark counts."""
    return ShadowParams(key_settings=False, t_acq_s=1e-3, n_runs=30, n_sigma=1.0,
                        swap_probability=P_SW,
                        sat_dark_count_rate_hz=100.0, accidental_model=accidental_model,
                        constellation_reading=reading, space_links=True).with_(
        background_rate_hz=1e4, dark_count_rate_hz=100.0)


def dd_params(accidental_model: str = "physical") -> ShadowParams:
    """Double downlinks: 10 ms memories, 10 kHz background (100 Hz dark counts)."""
    return ShadowParams(key_settings=False, t_acq_s=1e-2, n_runs=30, n_sigma=1.0,
                        accidental_model=accidental_model).with_(background_rate_hz=1e4,
                                                                 dark_count_rate_hz=100.0)


def _angle_deg(lat1, lon1, lat2, lon2):
    """Great-circle angle (deg) between points (deg)."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dl = np.radians(np.asarray(lon2) - lon1)
    c = np.sin(p1) * np.sin(p2) + np.cos(p1) * np.cos(p2) * np.cos(dl)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def _reading_stats(s) -> dict:
    rlat, rlon = s.reference[1], s.reference[2]
    ok = s.passed
    sep = _angle_deg(rlat, rlon, s.latitude_deg[ok], s.longitude_deg[ok])
    hops = s.extra["hops"]
    return dict(**shadow_stats(s), fraction_of_union=s.fraction,
                max_separation_deg=float(sep.max()) if sep.size else 0.0,
                max_separation_km=float(np.radians(sep.max()) * 6371.0) if sep.size else 0.0,
                area_beyond_90deg_km2=float(s.cell_area_m2[ok][sep > 90.0].sum() / 1e6)
                if sep.size else 0.0,
                max_hops=int(hops[ok].max()) if ok.any() else -1,
                n_shadow_cells_2plus_hops=int((hops[ok] >= 2).sum()),
                satellites_serving=int(np.unique(_serving(s)[ok]).size) if ok.any() else 0,
                reference_satellites=np.flatnonzero(s.extra["reference_in_shadow_of"]))


def _serving(s):
    """For each cell of a constellation shadow, the first satellite whose single shadow holds
    it (-1: none)."""
    out = np.full(s.cells.size, -1)
    for k, single in reversed(list(enumerate(s.extra["satellite_shadows"]))):
        out[np.isin(s.cells, single.cells[single.passed])] = k
    return out


def _dd_stats(shadows) -> dict:
    cells = [s.cells[s.passed] for s in shadows]
    allc = np.concatenate(cells)
    overlap = int(allc.size - np.unique(allc).size)
    diam = []
    for s in shadows:
        ok = s.passed
        if ok.any():
            sep = _angle_deg(s.reference[1], s.reference[2], s.latitude_deg[ok],
                             s.longitude_deg[ok])
            diam.append(2 * np.radians(sep.max()) * 6371.0)
    return dict(fractions=[s.fraction for s in shadows],
                areas_km2=[s.shadow_area_m2 / 1e6 for s in shadows],
                cells_in_two_shadows=overlap, max_diameter_km=float(max(diam, default=0.0)))


def make(ctx) -> Figure:
    step = 1.0 if ctx.quick else 0.25
    grid = make_grid(step)
    times_s = (0.0,) if ctx.quick else (0.0, 600.0)
    c = Constellation(polar_ring(N_SAT, ALTITUDE_M, EPOCH))
    ts = timescale()
    res, dd, rows = {}, {}, []
    jobs = [(t, m) for t in times_s for m in MODELS if t == 0.0 or m == "physical"]
    for t, m in ctx.bar(jobs, "constellation: instants"):
        st = c.at(ts.utc(2026, 6, 21, 0, 0, t))
        ids = list(st.ids)
        for reading in READINGS:
            # the same generator for both readings: the same single-downlink shadows
            s = compute_shadows(ctx.rng(NAME, "constellation", t, m), "constellation", ids,
                                st.position_ecef_m, st.velocity_ecef_mps, int(t * 1e9), grid,
                                single_params(reading, m))[0]
            res[(t, m, reading)] = s
            rows.append(dict(time_s=t, accidental_model=m, reading=reading,
                             **_reading_stats(s)))
        dd[(t, m)] = compute_shadows(ctx.rng(NAME, "dd", t, m), "double_downlink", ids,
                                     st.position_ecef_m, st.velocity_ecef_mps, int(t * 1e9),
                                     grid, dd_params(m))
    row = {(r["time_s"], r["accidental_model"], r["reading"]): r for r in rows}
    dds = {k: _dd_stats(v) for k, v in dd.items()}

    # ---------------------------------------------------------------- drawing
    plt = pyplot()
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch
    fig = plt.figure(figsize=(12.0, 7.6))
    gs = fig.add_gridspec(2, 3, width_ratios=[1, 1, 0.035], wspace=0.22, hspace=0.3)
    from matplotlib.colors import to_hex
    colors = [to_hex(c) for c in plt.get_cmap("tab10")(np.arange(N_SAT))]
    ax = fig.add_subplot(gs[0, 0])
    draw_outlines(ax, WORLD)
    for k, s in enumerate(dd[(0.0, "physical")]):
        vis = ~s.passed
        draw_cells(ax, s.latitude_deg[vis], s.longitude_deg[vis], color="0.9",
                   grid_step_deg=step, zorder=1)
    for k, s in enumerate(dd[(0.0, "physical")]):
        draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed], color=colors[k],
                   grid_step_deg=step)
        ax.plot(s.subsatellite_deg[1], s.subsatellite_deg[0], "+", color="k", ms=5, zorder=6)
    d0 = dds[(0.0, "physical")]
    ax.set_title(f"Double downlink, 10 ms: one shadow per satellite\n"
                 f"largest {d0['max_diameter_km']:,.0f} km across, "
                 f"{d0['cells_in_two_shadows']} cells shared by two shadows")
    ax.set_xlabel("")

    axb = fig.add_subplot(gs[0, 1])
    labels, vals, cols = [], [], []
    for m in MODELS:
        for reading, col in zip(READINGS, ("#1f4e9c", "#d95f02")):
            labels.append(f"{reading}\n({m})")
            vals.append(row[(0.0, m, reading)]["fraction_of_union"])
            cols.append(col)
    bars = axb.bar(range(len(vals)), vals, color=cols)
    for b, v in zip(bars, vals):
        axb.annotate(f"{v:.3f}", (b.get_x() + b.get_width() / 2, v), xytext=(0, 2),
                     textcoords="offset points", ha="center", fontsize=8)
    axb.set_xticks(range(len(vals)), labels, fontsize=7.5)
    axb.set_ylabel("shadow / union of visibility shadows")
    axb.set_title("Fraction of the union of visibility shadows (t = 0)\n"
                  "1 ms, p_sw = 0.9, 10 kHz background, 100 Hz dark counts")
    axb.set_aspect("auto")

    hop_max = N_SAT // 2
    cmap = ListedColormap(plt.get_cmap("plasma")(np.linspace(0.0, 0.9, hop_max + 1)))
    norm = BoundaryNorm(np.arange(-0.5, hop_max + 1.5), cmap.N)
    sc = None
    for j, reading in enumerate(READINGS):
        s = res[(0.0, "physical", reading)]
        r = row[(0.0, "physical", reading)]
        ax = fig.add_subplot(gs[1, j])
        draw_outlines(ax, WORLD)
        vis = ~s.passed
        draw_cells(ax, s.latitude_deg[vis], s.longitude_deg[vis], color="0.9",
                   grid_step_deg=step, zorder=1)
        sc = draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed],
                        s.extra["hops"][s.passed], grid_step_deg=step, cmap=cmap, vmin=None,
                        vmax=None)
        sc.set_norm(norm)
        ax.plot(s.reference[2], s.reference[1], "*", color="cyan", mec="k", mew=0.5, ms=11,
                zorder=7)
        what = ("connectivity reading (the paper's figure)" if reading == "connectivity"
                else "swap_test reading (the engine's default)")
        ax.set_title(f"{what}: {r['fraction_of_union']:.3f} of the union\nfarthest passing "
                     f"cell {r['max_separation_deg']:.0f} deg ({r['max_separation_km']:,.0f} km)"
                     f" from the reference, {r['max_hops']} hops")
        if j:
            ax.set_ylabel("")
    cb = fig.colorbar(sc, cax=fig.add_subplot(gs[1, 2]), ticks=np.arange(hop_max + 1))
    cb.set_label("space-space links on the route (hops)")
    fig.legend(handles=[Patch(color="0.9", label="visible from some satellite (union)"),
                        plt.Line2D([], [], marker="*", color="cyan", mec="k", ls="",
                                   label="reference (under the first satellite)"),
                        plt.Line2D([], [], marker="+", color="k", ls="",
                                   label="sub-satellite points")],
               loc="upper center", ncol=3, frameon=False, bbox_to_anchor=(0.5, 0.955))
    fig.suptitle("10 satellites in one polar orbit at 500 km: double downlinks (10 ms) "
                 "against single downlinks joined by inter-satellite swaps (1 ms)", y=0.99)
    caption(fig, f"Grid {step:g} deg, 2026-06-21 00:00 UTC, physical accidental model (bars: "
                 "both models). connectivity: a cell passes when it and the reference each "
                 "pass a single-downlink test with satellites joined by space links; "
                 "swap_test: also the end-to-end swap test with p_sw^(hops + 1). 1-sigma "
                 "tests, 30 runs, 1e7 pairs/s, 10 kHz background at the "
                 "ground, 100 Hz dark counts at the ground and on board, satellite background "
                 "0 Hz; space-space entanglement deterministic and ideal, space links where the "
                 "line of sight clears the Earth + 100 km.")

    rrd = ctx.path(NAME, "rrd")
    snaps = []
    for t in times_s:
        group = list(dd[(t, "physical")])
        for reading in READINGS:
            group.append(dataclasses.replace(res[(t, "physical", reading)],
                                             satellite_ids=[reading]))
        snaps.append((t, group))
    shadow_rrd(rrd, snaps)

    # ---------------------------------------------------------------- statements
    conn = row[(0.0, "physical", "connectivity")]
    swap = row[(0.0, "physical", "swap_test")]
    connp = row[(0.0, "paper", "connectivity")]
    swapp = row[(0.0, "paper", "swap_test")]
    later = [r for r in rows if r["time_s"] > 0]
    statements = [
        Statement("With inter-satellite swaps (1 ms) the shadow is patchy but much larger "
                  "than the double-downlink network (10 ms).",
                  f"connectivity reading: {conn['shadow_area_km2']:,.0f} km^2 "
                  f"({conn['fraction_of_union']:.3f} of the union of visibility shadows; paper "
                  f"model {connp['fraction_of_union']:.3f}); swap_test reading "
                  f"{swap['shadow_area_km2']:,.0f} km^2 ({swap['fraction_of_union']:.3f}; paper "
                  f"model {swapp['fraction_of_union']:.3f}); the largest double-downlink shadow "
                  f"{max(d0['areas_km2']):,.0f} km^2"
                  + "".join(f"; at t = {r['time_s']:g} s {r['reading']} "
                            f"{r['fraction_of_union']:.3f}" for r in later),
                  bool(conn["shadow_area_km2"] > 3 * max(d0["areas_km2"])),
                  "holds in the connectivity reading; in the swap_test reading a route of h "
                  "links needs p_sw^(h+1): at 0.9 two or more links give S <= 2.06 before "
                  f"noise ({swap['n_shadow_cells_2plus_hops']} such cells pass, by "
                  "fluctuation), so only the reference's satellite and its neighbours remain"),
        Statement("Cities under the orbit on opposite sides of the Earth, each within a patch, "
                  "share entanglement.",
                  f"farthest passing cell from the reference: {conn['max_separation_deg']:.0f} "
                  f"deg ({conn['max_separation_km']:,.0f} km, {conn['max_hops']} hops) in the "
                  f"connectivity reading, {swap['max_separation_deg']:.0f} deg "
                  f"({swap['max_separation_km']:,.0f} km, {swap['max_hops']} hops) in "
                  f"swap_test; area beyond 90 deg: {conn['area_beyond_90deg_km2']:,.0f} vs "
                  f"{swap['area_beyond_90deg_km2']:,.0f} km^2",
                  bool(conn["max_separation_deg"] > 150),
                  "the paper's figure is the connectivity reading: under swap_test nothing "
                  "beyond the neighbouring satellites' shadows connects"),
        Statement("In the double downlink (10 ms) the shadows are disconnected: the network is "
                  "continental in scale.",
                  f"{d0['cells_in_two_shadows']} grid cells lie in two satellites' double-"
                  f"downlink shadows; largest shadow {d0['max_diameter_km']:,.0f} km across; "
                  "areas " + ", ".join(f"{a:,.0f}" for a in d0["areas_km2"]) + " km^2",
                  bool(d0["cells_in_two_shadows"] == 0 and d0["max_diameter_km"] < 6000),
                  "neighbouring satellites are 36 deg (about 4,000 km) apart on the ground"),
        Statement("Which reading of the constellation shadow the paper's figure shows "
                  "(patches under the whole ring).",
                  f"connectivity: patches under {conn['satellites_serving']} of {N_SAT} "
                  f"satellites, fraction {conn['fraction_of_union']:.3f}; swap_test: under "
                  f"{swap['satellites_serving']}, fraction {swap['fraction_of_union']:.3f}",
                  None,
                  "the figure matches the connectivity reading; the engine's default "
                  "(ShadowParams.constellation_reading = 'swap_test') does not reproduce it"),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "A 10-satellite polar ring at 500 km: per-satellite double-downlink shadows "
                 "(10 ms) and the constellation shadow of single downlinks joined by "
                 "inter-satellite swaps (1 ms, p_sw = 0.9) in its two readings, connectivity "
                 "(the paper's figure) and swap_test.",
                 params=dict(grid_step_deg=step, n_satellites=N_SAT, altitude_m=ALTITUDE_M,
                             epoch_utc=EPOCH, times_s=list(times_s), swap_probability=P_SW,
                             t_acq_single_s=1e-3, t_acq_double_downlink_s=1e-2, n_runs=30,
                             n_sigma=1.0, background_rate_hz=1e4, dark_count_rate_hz=100.0,
                             sat_dark_count_rate_hz=100.0, sat_background_rate_hz=0.0,
                             atmosphere_margin_m=100e3, reference="subsatellite (first "
                             "satellite)", readings=list(READINGS), accidental_models=list(MODELS),
                             space_links=True, engine="monte_carlo"),
                 data=dict(readings=rows,
                           double_downlink={f"{t:g}_{m}": v for (t, m), v in dds.items()},
                           cells={r: dict(latitude_deg=s.latitude_deg[s.passed],
                                          longitude_deg=s.longitude_deg[s.passed],
                                          hops=s.extra["hops"][s.passed])
                                  for (t, m, r), s in res.items()
                                  if t == 0.0 and m == "physical"}),
                 statements=statements)
    return ctx.save(out, fig, rrd)
