"""``fig:secure_precision_shadow``: 1 ns clock-synchronisation precision shadows with and
without the Bell constraint (the single-uplink Bell test at 1 sigma), for several N_min
(docs/physics.md §5.7).  A polar 500 km satellite overhead (0 N, 0 E); the paper gives
neither t_acq nor the satellite's background for this figure: 1 ms (its default) and
``sat_background_rate_hz`` = 0 (ShadowParams' default), 10 ms as a sensitivity run."""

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

NAME = "secure_precision_shadow"
PAPER_LABEL = "fig:secure_precision_shadow"
TITLE = "1 ns sync precision shadows with and without the Bell constraint"

#: N_min of the three map rows (top to bottom, as in the paper: increasing).
MAP_N_MIN = (1.0, 10.0, 30.0)
#: N_min of the scan curve.
SCAN_N_MIN = (1.0, 2.0, 3.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0)
T_ACQ_S = 1e-3
T_ACQ_SENSITIVITY_S = 1e-2
TARGET_S = 1e-9
EXTENT = (-25, 25, -25, 25)
#: Radius (deg from the sub-satellite point) of the core the statements also report: outside
#: it the precision shadow is a thin tail along the v_rad = 0 line, where t_bin -> 0 whatever
#: eta_up is.
CORE_DEG = 5.0


def params(n_min: float, t_acq_s: float = T_ACQ_S, accidental_model: str = "paper") \
        -> ShadowParams:
    """The figure's setting: 1 ns target, 1e7 pairs/s, ground 1 kHz background and 100 Hz
    dark counts (defaults; the uplink's ground end is local, so only its dark counts
    matter), satellite 100 Hz dark counts and no background."""
    return ShadowParams(key_settings=False, t_acq_s=t_acq_s, qcs_n_min=n_min, qcs_target_s=TARGET_S,
                        accidental_model=accidental_model)


def _pair(ctx, grid, n_min, t_acq_s, model):
    pos, vel = overhead(0.0, 0.0)
    p = params(n_min, t_acq_s, model)
    prec = compute_shadow(ctx.rng(NAME, "precision", n_min, t_acq_s, model), "qcs_precision",
                          "polar_500km", pos, vel, 0, grid, p)
    sec = compute_shadow(ctx.rng(NAME, "secure", n_min, t_acq_s, model), "qcs_secure",
                         "polar_500km", pos, vel, 0, grid, p)
    return prec, sec


def _row(prec, sec, n_min, t_acq_s, model):
    a_p, a_s = prec.shadow_area_m2 / 1e6, sec.shadow_area_m2 / 1e6
    inside = bool(not (sec.passed & ~prec.passed).any())
    core = np.hypot(prec.latitude_deg, prec.longitude_deg) <= CORE_DEG
    pc, sc_ = prec.passed & core, sec.passed & core
    a_pc, a_sc = prec.cell_area_m2[pc].sum() / 1e6, sec.cell_area_m2[sc_].sum() / 1e6
    return dict(n_min=n_min, t_acq_s=t_acq_s, accidental_model=model,
                precision_area_km2=a_p, secure_area_km2=a_s,
                secure_over_precision=a_s / a_p if a_p > 0 else float("nan"),
                n_precision_cells=int(prec.passed.sum()), n_secure_cells=int(sec.passed.sum()),
                n_precision_not_secure_cells=int((prec.passed & ~sec.passed).sum()),
                secure_over_precision_core=a_sc / a_pc if a_pc > 0 else float("nan"),
                secure_inside_precision=inside, visibility_area_km2=prec.visibility_area_m2 / 1e6)


def _cells(prec, sec) -> dict:
    """The precision shadow's cells and which of them are secure (the JSON's map)."""
    k = prec.passed
    return dict(latitude_deg=prec.latitude_deg[k], longitude_deg=prec.longitude_deg[k],
                secure=sec.passed[k])


def make(ctx) -> Figure:
    step = 0.5 if ctx.quick else 0.1
    grid = make_grid(step)
    scan = SCAN_N_MIN if not ctx.quick else (1.0, 3.0, 10.0, 30.0, 60.0)
    rows, maps = [], {}
    jobs = [(n, t, m) for m in ("paper", "physical") for t in (T_ACQ_S, T_ACQ_SENSITIVITY_S)
            for n in scan]
    for n, t, m in ctx.bar(jobs, "secure_precision: N_min scan"):
        prec, sec = _pair(ctx, grid, n, t, m)
        rows.append(_row(prec, sec, n, t, m))
        if m == "paper" and t == T_ACQ_S and n in MAP_N_MIN:
            maps[n] = (prec, sec)

    def sel(t, m):
        return [r for r in rows if r["t_acq_s"] == t and r["accidental_model"] == m]

    main = sel(T_ACQ_S, "paper")
    by_n = {r["n_min"]: r for r in main}

    # ---------------------------------------------------------------- drawing
    plt = pyplot()
    from matplotlib.patches import Patch
    fig = plt.figure(figsize=(11.0, 9.4))
    gs = fig.add_gridspec(3, 3, width_ratios=[1, 1, 1.25], wspace=0.42, hspace=0.32)
    for i, n in enumerate(MAP_N_MIN):
        prec, sec = maps[n]
        ax = fig.add_subplot(gs[i, 0])
        draw_outlines(ax, EXTENT)
        vis = ~prec.passed
        draw_cells(ax, prec.latitude_deg[vis], prec.longitude_deg[vis], color="0.9",
                   grid_step_deg=step, zorder=1)
        only = prec.passed & ~sec.passed
        draw_cells(ax, prec.latitude_deg[only], prec.longitude_deg[only], color="#8cc4ea",
                   grid_step_deg=step)
        draw_cells(ax, sec.latitude_deg[sec.passed], sec.longitude_deg[sec.passed],
                   color="#1f4e9c", grid_step_deg=step)
        ax.plot(0, 0, "+", color="k", ms=6, zorder=6)
        r = by_n[n]
        ax.set_title(f"N_min = {n:g}", fontweight="bold")
        if i < 2:
            ax.set_xlabel("")
        # zoom: the precision shadow is a band across the ground track
        zoom = fig.add_subplot(gs[i, 1])
        draw_outlines(zoom, (-8, 8, -8, 8))
        draw_cells(zoom, prec.latitude_deg[vis], prec.longitude_deg[vis], color="0.9",
                   grid_step_deg=step, zorder=1)
        draw_cells(zoom, prec.latitude_deg[only], prec.longitude_deg[only], color="#8cc4ea",
                   grid_step_deg=step)
        draw_cells(zoom, sec.latitude_deg[sec.passed], sec.longitude_deg[sec.passed],
                   color="#1f4e9c", grid_step_deg=step)
        zoom.plot(0, 0, "+", color="k", ms=6, zorder=6)
        zoom.set_title(f"zoom: secure/precision {r['secure_over_precision']:.2f} "
                       f"({r['n_secure_cells']}/{r['n_precision_cells']} cells)", fontsize=8)
        zoom.set_ylabel("")
        if i < 2:
            zoom.set_xlabel("")

    ax = fig.add_subplot(gs[0:2, 2])
    styles = {("paper", T_ACQ_S): ("C0", "-", "paper model, 1 ms"),
              ("physical", T_ACQ_S): ("C1", "-", "physical model, 1 ms"),
              ("paper", T_ACQ_SENSITIVITY_S): ("C0", ":", "paper model, 10 ms"),
              ("physical", T_ACQ_SENSITIVITY_S): ("C1", ":", "physical model, 10 ms")}
    for (m, t), (c, ls, lab) in styles.items():
        rr = [r for r in sel(t, m) if r["precision_area_km2"] > 0]
        ax.plot([r["n_min"] for r in rr], [r["secure_over_precision"] for r in rr], ls,
                color=c, marker="o", ms=3, label=lab)
    ax.axvline(30, color="0.5", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("N_min (minimum mean pairs)")
    ax.set_ylabel("secure / precision shadow area")
    ax.set_title("Secure part of the precision shadow")
    ax.legend(loc="lower right", fontsize=7)
    ax2 = fig.add_subplot(gs[2, 2])
    pos_ = [r for r in main if r["precision_area_km2"] > 0]
    ax2.plot([r["n_min"] for r in pos_], [r["precision_area_km2"] / 1e3 for r in pos_], "-o",
             ms=3, color="#8cc4ea", label="precision shadow")
    ax2.plot([r["n_min"] for r in pos_], [r["secure_area_km2"] / 1e3 for r in pos_], "--o",
             ms=3, color="#1f4e9c", label="quantum-secure part")
    gone = [r["n_min"] for r in main if r["precision_area_km2"] == 0]
    if gone:
        ax2.annotate(f"empty at N_min >= {min(gone):g}", xy=(0.97, 0.93),
                     xycoords="axes fraction", ha="right", fontsize=7)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("N_min")
    ax2.set_ylabel("area (10^3 km^2)")
    ax2.set_title("Areas (paper model, 1 ms)")
    ax2.legend(fontsize=7)
    fig.suptitle("1 ns sync precision shadows, polar 500 km satellite over (0, 0): "
                 "with (dark) and without (light) the 1-sigma uplink Bell test", y=0.965)
    fig.legend(handles=[Patch(color="0.9", label="visible, t_bin > 1 ns"),
                        Patch(color="#8cc4ea", label="precision shadow only (Bell test fails)"),
                        Patch(color="#1f4e9c", label="quantum-secure precision shadow")],
               loc="upper center", ncol=3, bbox_to_anchor=(0.4, 0.945), frameon=False)
    caption(fig, f"Grid {step:g} deg. t_bin = N_min |v_rad| / (R eta_up c) <= 1 ns, "
                 "R = 1e7 pairs/s; secure: also the single-uplink Bell test at 1 sigma, "
                 "t_acq = 1 ms, 30 runs, paper accidental model (curves: physical model and "
                 "10 ms too). Satellite background 0 Hz (the paper gives none), satellite "
                 "dark counts 100 Hz, ground dark counts 100 Hz. +: sub-satellite point.")

    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(i * 60.0, list(maps[n])) for i, n in enumerate(MAP_N_MIN)])

    # ---------------------------------------------------------------- statements
    r30 = by_n[30.0]
    r30_10 = {r["n_min"]: r for r in sel(T_ACQ_SENSITIVITY_S, "paper")}[30.0]
    r30_ph = {r["n_min"]: r for r in sel(T_ACQ_S, "physical")}[30.0]
    r1 = by_n[1.0]
    areas = [r["precision_area_km2"] for r in main]
    ratio_main = [r["secure_over_precision"] for r in main if r["precision_area_km2"] > 0]
    exact = r30["secure_over_precision"] >= 0.99
    statements = [
        Statement("With N_min = 30 the precision shadow equals its quantum-secure part.",
                  f"N_min = 30: secure / precision area {r30['secure_over_precision']:.3f} "
                  f"({r30['n_secure_cells']} of {r30['n_precision_cells']} cells; physical "
                  f"model {r30_ph['secure_over_precision']:.3f}) at 1 ms; "
                  f"{r30_10['secure_over_precision']:.3f} at 10 ms; within {CORE_DEG:g} deg of "
                  f"the sub-satellite point {r30['secure_over_precision_core']:.3f} at 1 ms; "
                  f"N_min = 1: "
                  f"{r1['secure_over_precision']:.2f}. Satellite background 0 Hz.",
                  bool(exact),
                  f"within {CORE_DEG:g} deg of the sub-satellite point the two agree at 1 ms "
                  "(the paper's default t_acq); the rest of the precision shadow is a thin "
                  "tail along the line across the ground track where v_rad = 0: there t_bin "
                  "-> 0 whatever eta_up is, so the tail reaches beyond the uplink Bell shadow "
                  "(whose edge is sparse at 1 ms; how much of the tail the grid resolves "
                  "depends on the grid step). At 10 ms the larger Bell shadow covers it. The "
                  "paper gives neither this figure's t_acq nor the satellite's background (a "
                  "satellite background would shrink the Bell part only)"),
        Statement("As N_min increases the precision shadow shrinks.",
                  "precision area " + ", ".join(f"{a:,.0f}" for a in areas) + " km^2 at N_min "
                  + ", ".join(f"{r['n_min']:g}" for r in main),
                  bool(all(a >= b for a, b in zip(areas, areas[1:])) and areas[0] > areas[-1]),
                  "t_bin grows in proportion to N_min"),
        Statement("...and eventually becomes identical to its quantum-secure counterpart.",
                  "secure fraction " + ", ".join(f"{x:.2f}" for x in ratio_main)
                  + " (paper model, 1 ms, increasing N_min)",
                  bool(ratio_main[-1] > ratio_main[0] and ratio_main[-1] >= 0.99),
                  "the uplink Bell shadow does not depend on N_min: the precision shadow "
                  "shrinks into it, but for the v_rad = 0 tail at 1 ms, fully at 10 ms ("
                  + ", ".join(f"{r['secure_over_precision']:.2f}"
                              for r in sel(T_ACQ_SENSITIVITY_S, "paper")
                              if r["precision_area_km2"] > 0)
                  + "). Satellite background 0 Hz."),
        Statement("(not stated) the secure shadow always lies inside the precision shadow",
                  f"inside in all {len(rows)} (N_min, t_acq, model) runs: "
                  f"{all(r['secure_inside_precision'] for r in rows)}", None,
                  "by definition (an intersection)"),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "1 ns sync precision shadows (light) and their quantum-secure part (dark: the "
                 "single-uplink Bell test at 1 sigma also passes) for N_min = 1, 10, 30; "
                 "satellite background 0 Hz.",
                 params=dict(grid_step_deg=step, t_acq_s=T_ACQ_S,
                             t_acq_sensitivity_s=T_ACQ_SENSITIVITY_S, n_runs=30, n_sigma=1.0,
                             qcs_target_s=TARGET_S, map_n_min=list(MAP_N_MIN),
                             scan_n_min=list(scan), sat_background_rate_hz=0.0,
                             sat_dark_count_rate_hz=100.0, dark_count_rate_hz=100.0,
                             background_rate_hz=1e3, source_rate_hz=1e7, altitude_m=500e3,
                             subsatellite_deg=[0.0, 0.0], accidental_models=["paper", "physical"],
                             engine="monte_carlo"),
                 data=dict(scan=rows, maps={
                     f"n_min_{n:g}": dict(precision=shadow_stats(maps[n][0]),
                                          secure=shadow_stats(maps[n][1]),
                                          precision_cells=_cells(*maps[n]))
                     for n in MAP_N_MIN}),
                 statements=statements)
    return ctx.save(out, fig, rrd)
