"""``fig:dd_asym_noise``: double-downlink shadows with symmetric and asymmetric noise (20 ms
runs, 30 runs, 1 sigma, polar 500 km satellite overhead 0 N 0 E, reference station under it).
A station's noise rate is its background plus dark counts (the paper's "background rate as
effectively representing background plus dark count rate"): dark counts are 0 here."""

from __future__ import annotations

import numpy as np

from ..core.earth.grid import make_grid
from ..core.earth.stations import GroundStation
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

NAME = "dd_asym_noise"
PAPER_LABEL = "fig:dd_asym_noise"
TITLE = "Double downlink: symmetric vs asymmetric noise"

T_ACQ_S = 20e-3
#: The paper's asymmetric pairs (low, high) Hz; each has the geometric mean of a symmetric case.
PAIRS = ((100.0, 1e4), (1e3, 1e5))
SYM_RATES = (100.0, 1e3, 1e4, 1e5)
MODELS = ("paper", "physical")


def params(accidental_model: str, cell_noise_hz: float) -> ShadowParams:
    return ShadowParams(key_settings=False, t_acq_s=T_ACQ_S, n_runs=30, n_sigma=1.0,
                        accidental_model=accidental_model).with_(
        background_rate_hz=cell_noise_hz, dark_count_rate_hz=0.0)


def _kind(ref_hz, cell_hz) -> str:
    return "sym" if ref_hz == cell_hz else ("noisy_cells" if cell_hz > ref_hz else "noisy_ref")


def _hz(x: float) -> str:
    return f"{x / 1e3:g} kHz" if x >= 1e3 else f"{x:g} Hz"


def make(ctx) -> Figure:
    step = 1.0 if ctx.quick else 0.25
    grid = make_grid(step)
    pos, vel = overhead(0.0, 0.0)
    configs = [(r, r) for r in SYM_RATES] + [(lo, hi) for lo, hi in PAIRS] + \
        [(hi, lo) for lo, hi in PAIRS]
    shadows, rows = {}, []
    jobs = [(m, c) for m in MODELS for c in configs]
    for model, (ref_hz, cell_hz) in ctx.bar(jobs, "dd_asym_noise: configurations"):
        ref = GroundStation("ref", 0.0, 0.0, background_rate_hz=ref_hz, dark_count_rate_hz=0.0)
        s = compute_shadow(ctx.rng(NAME, model, ref_hz, cell_hz), "double_downlink",
                           "polar_500km", pos, vel, 0, grid, params(model, cell_hz), ref)
        shadows[(model, ref_hz, cell_hz)] = s
        rows.append(dict(accidental_model=model, reference_noise_hz=ref_hz,
                         cell_noise_hz=cell_hz, kind=_kind(ref_hz, cell_hz),
                         geometric_mean_hz=float(np.sqrt(ref_hz * cell_hz)), **shadow_stats(s)))

    def area(model, a, b):
        return shadows[(model, a, b)].shadow_area_m2 / 1e6

    # per pair, model and placement: asymmetric area vs symmetric at the larger, the geometric
    # mean and the smaller rate
    comp = []
    for model in MODELS:
        for lo, hi in PAIRS:
            gm = float(np.sqrt(lo * hi))
            for placement, (ra, rc) in (("noisy_cells", (lo, hi)), ("noisy_ref", (hi, lo))):
                a = area(model, ra, rc)
                comp.append(dict(accidental_model=model, low_hz=lo, high_hz=hi,
                                 placement=placement, asym_km2=a,
                                 sym_high_km2=area(model, hi, hi), sym_gm_km2=area(model, gm, gm),
                                 sym_low_km2=area(model, lo, lo)))

    def c(model, lo, placement):
        return next(x for x in comp if x["accidental_model"] == model and x["low_hz"] == lo
                    and x["placement"] == placement)

    # ------------------------------------------------------------ drawing
    plt = pyplot()
    fig = plt.figure(figsize=(10.5, 8.6))
    gs = fig.add_gridspec(3, 4, height_ratios=[1, 1, 0.9], hspace=0.55, wspace=0.22)
    ext = (-30, 30, -27, 27)
    col_titles = ("symmetric, geometric mean", "asymmetric, noisy cells",
                  "symmetric, larger rate", "asymmetric, noisy reference")
    for i, (lo, hi) in enumerate(PAIRS):
        gm = float(np.sqrt(lo * hi))
        for j, (ra, rc) in enumerate(((gm, gm), (lo, hi), (hi, hi), (hi, lo))):
            ax = fig.add_subplot(gs[i, j])
            draw_outlines(ax, ext)
            s = shadows[("paper", ra, rc)]
            draw_cells(ax, s.latitude_deg[~s.passed], s.longitude_deg[~s.passed],
                       color="#b9d7ee", grid_step_deg=step, zorder=1)
            draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed],
                       color="#1f4e9c", grid_step_deg=step)
            ax.plot(0.0, 0.0, "*", color="crimson", ms=7, zorder=6)
            ax.set_title(f"{col_titles[j]}\nreference {_hz(ra)}, cells {_hz(rc)}\n"
                         f"area {s.shadow_area_m2 / 1e12:.2f} million km^2", fontsize=7.5)
            if j:
                ax.set_ylabel("")
            if i == 0:
                ax.set_xlabel("")
    # bar chart: every configuration in both models
    axb = fig.add_subplot(gs[2, :])
    labels = [f"{_hz(a)} / {_hz(b)}" for a, b in configs]
    x = np.arange(len(configs))
    for k, (model, colr) in enumerate(zip(MODELS, ("#1f4e9c", "#b5401b"))):
        axb.bar(x + (k - 0.5) * 0.38, [area(model, a, b) / 1e6 for a, b in configs], 0.38,
                color=colr, label=f"{model} accidental model")
    axb.set_xticks(x, labels, rotation=20, ha="right")
    axb.set_xlabel("noise rate at the reference / at the grid cells")
    axb.set_ylabel("Bell-shadow area (million km^2)")
    axb.axvline(3.5, color="0.6", lw=0.6)
    axb.axvline(5.5, color="0.6", lw=0.6)
    ymax = axb.get_ylim()[1]
    axb.set_ylim(0, ymax * 1.22)
    for xc, txt in ((1.5, "symmetric"), (4.5, "asymmetric, noisy cells"),
                    (6.5, "asymmetric, noisy reference")):
        axb.text(xc, ymax * 1.2, txt, ha="center", va="top", fontsize=7.5)
    axb.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7)
    caption(fig, f"Double downlink, polar 500 km satellite overhead 0 N 0 E, reference "
                 f"station under it (*). t_acq = {T_ACQ_S * 1e3:g} ms, 30 runs, 1 sigma, "
                 f"1e7 pairs/s; noise = background + dark counts per station. Maps: paper "
                 f"accidental model, {step:g} deg cells, dark: Bell test with the reference "
                 "passes, light: visible. Rows: (100 Hz, 10 kHz) and (1 kHz, 100 kHz), "
                 "geometric means 1 and 10 kHz.")
    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(float(i), [shadows[("paper",) + cfg]]) for i, cfg in enumerate(configs)])

    # ------------------------------------------------------------ statements
    def closer_to_high(x):
        return abs(x["asym_km2"] - x["sym_high_km2"]) < abs(x["asym_km2"] - x["sym_gm_km2"])

    def resolvable(x):
        return abs(x["sym_high_km2"] - x["sym_gm_km2"]) > 0.1 * x["sym_gm_km2"]

    def line(x):
        return (f"{_hz(x['low_hz'])}/{_hz(x['high_hz'])}: asymmetric {x['asym_km2'] / 1e6:.2f}, "
                f"symmetric at larger rate {x['sym_high_km2'] / 1e6:.2f}, at geometric mean "
                f"{x['sym_gm_km2'] / 1e6:.2f}, at smaller rate {x['sym_low_km2'] / 1e6:.2f}")

    statements = []
    for model in MODELS:
        for placement, where in (("noisy_cells", "larger noise at the grid cells"),
                                 ("noisy_ref", "larger noise at the reference")):
            xs = [c(model, lo, placement) for lo, _ in PAIRS]
            # a comparison resolves the claim only where the symmetric shadows at the larger
            # rate and at the geometric mean differ by more than 10 %
            res = [x for x in xs if resolvable(x)]
            ok = bool(res) and all(closer_to_high(x) for x in res)
            if not res:
                why = ("not resolved: the symmetric shadows at the larger rate and at the "
                       "geometric mean differ by < 10 %, noise barely moves this model's shadow "
                       "(noise accidentals 1/100 of the paper model's, docs/physics.md §3.5)")
            elif placement == "noisy_cells":
                why = ("away from the satellite the cell's link is the weak one: its own noise "
                       "sets the accidentals there")
            else:
                why = ("the reference under the satellite receives so much signal that its own "
                       "noise matters little: the shadow follows the cells' smaller rate")
            statements.append(Statement(
                "The larger noise rate sets the shadow size, not the geometric mean "
                f"({model} model, {where}).",
                "million km^2: " + "; ".join(line(x) for x in xs), bool(ok), why))
    spread = {m: float(np.ptp([area(m, r, r) for r in SYM_RATES]) /
                       max(area(m, SYM_RATES[0], SYM_RATES[0]), 1e-9)) for m in MODELS}
    sym_areas = {m: ", ".join(f"{area(m, r, r) / 1e6:.2f}" for r in SYM_RATES) for m in MODELS}
    statements.append(Statement(
        "(not stated) symmetric shadows shrink with the noise rate (100 Hz to 100 kHz)",
        f"symmetric areas {sym_areas['paper']} (paper), {sym_areas['physical']} "
        f"(physical) million km^2 at {', '.join(_hz(r) for r in SYM_RATES)}; relative spread "
        f"{spread['paper']:.2f} (paper), {spread['physical']:.2f} (physical)", None,
        "docs/physics.md §3.5: the physical model's 1 ns window makes noise matter little"))
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "Double-downlink Bell shadows against a reference under the satellite with "
                 "symmetric and asymmetric noise (geometric means equal), both placements of "
                 "the larger noise and both accidental models.",
                 params=dict(grid_step_deg=step, t_acq_s=T_ACQ_S, n_runs=30, n_sigma=1.0,
                             dark_count_rate_hz=0.0, source_rate_hz=1e7, altitude_m=500e3,
                             subsatellite_deg=[0.0, 0.0], reference="station at 0 N 0 E",
                             asymmetric_pairs_hz=[list(p) for p in PAIRS],
                             symmetric_rates_hz=list(SYM_RATES),
                             accidental_models=list(MODELS), engine="monte_carlo"),
                 data=dict(configurations=rows, comparisons=comp),
                 statements=statements)
    return ctx.save(out, fig, rrd)
