"""``fig:q_net_compare`` (with ``fig:scenario3``): two independent single downlinks joined by
an entanglement swap on board versus the double downlink, a polar 500 km satellite overhead
(0 N, 0 E), the reference under it; 10 ms (the memories' coherence time), 1 kHz background,
100 Hz dark counts at every detector, 1 sigma, 30 runs (docs/physics.md §5.4)."""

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

NAME = "q_net_compare"
PAPER_LABEL = "fig:q_net_compare"
TITLE = "Independent downlinks + swap versus double downlink"

#: p_sw of the map panels (the paper's middle and bottom, and its threshold).
MAP_P_SW = (0.9, 0.75, 0.72)
SCAN_P_SW = (0.70, 0.71, 0.72, 0.73, 0.74, 0.75, 0.775, 0.8, 0.85, 0.9, 0.95, 1.0)
QUICK_SCAN_P_SW = (0.70, 0.71, 0.72, 0.73, 0.75, 0.8, 0.9, 1.0)
MODELS = ("paper", "physical")
EXTENT = (-27, 27, -27, 27)
S_MAX = 2 * np.sqrt(2)


def params(accidental_model: str = "paper", swap_probability: float = 0.9) -> ShadowParams:
    """The figure's setting: the same noise and t_acq for both scenarios."""
    return ShadowParams(key_settings=False, t_acq_s=1e-2, n_runs=30, n_sigma=1.0,
                        sat_dark_count_rate_hz=100.0,
                        accidental_model=accidental_model,
                        swap_probability=swap_probability).with_(background_rate_hz=1e3,
                                                                 dark_count_rate_hz=100.0)


def make(ctx) -> Figure:
    step = 0.5 if ctx.quick else 0.2
    grid = make_grid(step)
    scan = QUICK_SCAN_P_SW if ctx.quick else SCAN_P_SW
    pos, vel = overhead(0.0, 0.0)
    dd, swaps, rows = {}, {}, []
    jobs = [(m, None) for m in MODELS] + [(m, p) for m in MODELS for p in scan]
    for m, p_sw in ctx.bar(jobs, "q_net_compare: shadows"):
        if p_sw is None:
            s = compute_shadow(ctx.rng(NAME, "dd", m), "double_downlink", "polar_500km", pos,
                               vel, 0, grid, params(m))
            dd[m] = s
            rows.append(dict(scenario="double_downlink", accidental_model=m,
                             swap_probability=None, **shadow_stats(s)))
        else:
            s = compute_shadow(ctx.rng(NAME, "swap", m, p_sw), "swap", "polar_500km", pos,
                               vel, 0, grid, params(m, p_sw))
            swaps[(m, p_sw)] = s
            ok = np.isfinite(s.s_mean)
            rows.append(dict(scenario="swap", accidental_model=m, swap_probability=p_sw,
                             s_mean_max=float(np.max(s.s_mean[ok])) if ok.any() else None,
                             **shadow_stats(s)))

    def frac(m, p_sw=None):
        return (dd[m] if p_sw is None else swaps[(m, p_sw)]).fraction

    def area(m, p_sw=None):
        return (dd[m] if p_sw is None else swaps[(m, p_sw)]).shadow_area_m2 / 1e6

    # ---------------------------------------------------------------- drawing
    plt = pyplot()
    fig = plt.figure(figsize=(11.5, 7.4))
    gs = fig.add_gridspec(2, 5, width_ratios=[1, 1, 0.05, 0.32, 1.35], wspace=0.25,
                          hspace=0.32)
    panels = [("double downlink", dd["paper"])] + [
        (f"2 downlinks + swap, p_sw = {p:g}", swaps[("paper", p)]) for p in MAP_P_SW]
    sc = None
    for k, (title, s) in enumerate(panels):
        ax = fig.add_subplot(gs[k // 2, k % 2])
        draw_outlines(ax, EXTENT)
        fail = ~s.passed
        draw_cells(ax, s.latitude_deg[fail], s.longitude_deg[fail], color="0.88",
                   grid_step_deg=step, zorder=1)
        sc = draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed],
                        s.s_mean[s.passed], grid_step_deg=step, cmap="viridis", vmin=2.0,
                        vmax=S_MAX)
        ax.plot(0, 0, "+", color="crimson", ms=7, zorder=6)
        ax.set_title(f"{title}\nshadow/visibility {s.fraction:.3f} "
                     f"({int(s.passed.sum())} cells)", fontsize=8.5)
        if k % 2:
            ax.set_ylabel("")
        if k < 2:
            ax.set_xlabel("")
    cb = fig.colorbar(sc, cax=fig.add_subplot(gs[:, 2]))
    cb.set_label("S_mean of a passing cell (S_mean - sigma_S >= 2)")

    ax = fig.add_subplot(gs[:, 4])
    for m, c in zip(MODELS, ("C0", "C1")):
        ax.plot(scan, [frac(m, p) for p in scan], "-o", ms=3, color=c,
                label=f"swap, {m} model")
        ax.axhline(frac(m), color=c, ls="--", lw=1, label=f"double downlink, {m} model")
    ax.axvline(1 / np.sqrt(2), color="0.4", ls=":", lw=1)
    ax.annotate("1/sqrt 2: S <= 2 sqrt 2 p_sw = 2", (1 / np.sqrt(2), 0.02), xytext=(4, 0),
                textcoords="offset points", fontsize=7, rotation=90, va="bottom")
    for p in MAP_P_SW:
        ax.axvline(p, color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("swap success probability p_sw")
    ax.set_ylabel("Bell shadow area / visibility shadow area")
    ax.set_title("Shadow size against p_sw (same noise, 10 ms)")
    ax.set_ylim(0, None)
    ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("1-sigma Bell shadows for quantum networks: polar 500 km satellite over "
                 "(0, 0), reference under it (+), 10 ms, 1 kHz background", y=0.99)
    caption(fig, f"Grid {step:g} deg; maps: paper accidental model, coloured cells pass "
                 "(colour: S_mean), grey: visible but failing. t_acq = 10 ms (memory "
                 "coherence time), 30 runs, 1 sigma, background 1 kHz at the ground, dark "
                 "counts 100 Hz at the ground and on board, 1e7 pairs/s; a failed swap "
                 "delivers an uncorrelated pair.")
    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(0.0, [dd["paper"]])] + [
        (60.0 * (i + 1), [swaps[("paper", p)]]) for i, p in enumerate(MAP_P_SW)])

    # ---------------------------------------------------------------- statements
    def nums(m):
        return (f"{m}: swap {frac(m, 0.9):.3f} / {frac(m, 0.75):.3f} / {frac(m, 0.72):.4f} "
                f"at p_sw 0.9 / 0.75 / 0.72, double downlink {frac(m):.3f}")

    below = [p for p in scan if p <= 0.72]
    gone = {m: max(frac(m, p) for p in below) for m in MODELS}
    statements = [
        Statement("With p_sw = 0.9 the two-downlink shadow is larger than the "
                  "double-downlink shadow.",
                  "; ".join(nums(m) for m in MODELS),
                  bool(all(frac(m, 0.9) > frac(m) for m in MODELS))),
        Statement("...and denser than the double-downlink shadow.",
                  f"edge density (passing fraction of the outer annulus) swap p_sw 0.9 "
                  f"{swaps[('paper', 0.9)].edge_density:.2f} vs double downlink "
                  f"{dd['paper'].edge_density:.2f} (paper model); physical "
                  f"{swaps[('physical', 0.9)].edge_density:.2f} vs "
                  f"{dd['physical'].edge_density:.2f}",
                  bool(swaps[("paper", 0.9)].edge_density > dd["paper"].edge_density),
                  "the swapped shadow's S is pulled down by p_sw V_a V_b, so its edge thins "
                  "where both downlinks weaken; the double downlink has no p_sw factor"),
        Statement("With p_sw = 0.75 it is smaller than the double-downlink shadow.",
                  "; ".join(f"{m}: {frac(m, 0.75):.3f} vs {frac(m):.3f}" for m in MODELS),
                  bool(all(0 < frac(m, 0.75) < frac(m) for m in MODELS))),
        Statement("For p_sw <= 0.72 the two-downlink shadow vanishes (1 kHz noise, 100 Hz dark "
                  "counts).",
                  "; ".join(f"{m}: largest fraction at p_sw <= 0.72: {gone[m]:.4f} "
                            f"({int(swaps[(m, 0.72)].passed.sum())} cells at 0.72, "
                            f"{int(swaps[(m, 0.71)].passed.sum())} at 0.71)" for m in MODELS),
                  bool(all(gone[m] < 0.005 for m in MODELS)
                       and all(frac(m, 0.71) == 0 for m in MODELS)),
                  "S <= 2 sqrt 2 p_sw V_a V_b: 2.04 at p_sw = 0.72 before noise, so only rare "
                  "fluctuations of a few cells pass there and nothing below 1/sqrt 2 = 0.707 "
                  "(docs/physics.md §5.4)"),
        Statement("At p_sw = 0.9 the two-downlink shadow equals the full visibility shadow.",
                  f"fraction {frac('paper', 0.9):.3f} (paper model), "
                  f"{frac('physical', 0.9):.3f} (physical); even p_sw = 1: "
                  f"{frac('paper', 1.0):.3f}",
                  bool(frac("paper", 0.9) > 0.99),
                  "near the horizon the air mass (sec z) removes the link, so no shadow fills "
                  "its visibility shadow (docs/physics.md §8); the paper's 'equal' describes "
                  "its figure"),
        Statement("(not stated) areas of the map panels",
                  f"double downlink {area('paper'):,.0f} km^2, swap "
                  + ", ".join(f"{area('paper', p):,.0f}" for p in MAP_P_SW)
                  + f" km^2 at p_sw {', '.join(f'{p:g}' for p in MAP_P_SW)} (paper model)",
                  None),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "1-sigma Bell shadows of the double downlink and of two independent downlinks "
                 "joined by a swap of success probability p_sw = 0.9, 0.75, 0.72, with the "
                 "same noise and 10 ms acquisition; the shadow fraction against p_sw for both "
                 "accidental models.",
                 params=dict(grid_step_deg=step, t_acq_s=1e-2, n_runs=30, n_sigma=1.0,
                             background_rate_hz=1e3, dark_count_rate_hz=100.0,
                             sat_dark_count_rate_hz=100.0, sat_background_rate_hz=0.0,
                             source_rate_hz=1e7, altitude_m=500e3, subsatellite_deg=[0.0, 0.0],
                             reference="subsatellite", map_swap_probabilities=list(MAP_P_SW),
                             scan_swap_probabilities=list(scan), accidental_models=list(MODELS),
                             engine="monte_carlo"),
                 data=dict(shadows=rows, cells={
                     key: dict(latitude_deg=s.latitude_deg[s.passed],
                               longitude_deg=s.longitude_deg[s.passed],
                               s_mean=s.s_mean[s.passed])
                     for key, s in [("double_downlink", dd["paper"])]
                     + [(f"swap_{p:g}", swaps[("paper", p)]) for p in MAP_P_SW]}),
                 statements=statements)
    return ctx.save(out, fig, rrd)
