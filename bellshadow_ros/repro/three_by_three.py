"""``fig:3x3``: single-downlink Bell shadows of a polar 500 km satellite overhead (0 N, 0 E)
against acquisition time (0.5, 1, 5 ms), background (50, 10, 1 kHz) and confidence level
(5, 3, 1 sigma); 30 runs, 100 Hz dark counts at every detector, 1e7 pairs/s.  A fourth row
repeats the background row in the physical accidental model."""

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

NAME = "3x3"
PAPER_LABEL = "fig:3x3"
TITLE = "Single-downlink shadow against acquisition time, background and confidence level"

DARK_HZ = 100.0
#: The paper's rows: (row name, the varied quantity, its values in the paper's panel order,
#: the fixed t_acq_s, background_rate_hz, n_sigma; the varied one is replaced).
ROWS = (
    ("acquisition time", "t_acq_s", (0.5e-3, 1e-3, 5e-3)),
    ("background noise", "background_rate_hz", (5e4, 1e4, 1e3)),
    ("confidence level", "n_sigma", (5.0, 3.0, 1.0)),
)
BASE = dict(t_acq_s=0.5e-3, background_rate_hz=1e3, n_sigma=1.0)


def params(accidental_model: str = "paper", **kw) -> ShadowParams:
    """The paper's setting of one panel (``kw``: t_acq_s, background_rate_hz, n_sigma)."""
    v = {**BASE, **kw}
    return ShadowParams(key_settings=False, t_acq_s=v["t_acq_s"], n_runs=30, n_sigma=v["n_sigma"],
                        sat_dark_count_rate_hz=DARK_HZ,
                        accidental_model=accidental_model).with_(
        background_rate_hz=v["background_rate_hz"], dark_count_rate_hz=DARK_HZ)


def _label(key: str, value: float) -> str:
    if key == "t_acq_s":
        return f"t_acq = {value * 1e3:g} ms"
    if key == "background_rate_hz":
        return f"background {value / 1e3:g} kHz"
    return f"{value:g} sigma"


def _fmt(values, spec=".2f") -> str:
    return ", ".join(format(v, spec) for v in values)


def make(ctx) -> Figure:
    step = 1.0 if ctx.quick else 0.25
    grid = make_grid(step)
    pos, vel = overhead(0.0, 0.0)
    shadows, rows = {}, []
    jobs = [(m, r, key, v) for m in ("paper", "physical") for r, key, vals in ROWS for v in vals]
    for model, row, key, v in ctx.bar(jobs, "3x3: panels"):
        p = params(model, **{key: v})
        s = compute_shadow(ctx.rng(NAME, model, key, v), "single_downlink", "polar_500km",
                           pos, vel, 0, grid, p)
        shadows[(model, key, v)] = s
        rows.append(dict(accidental_model=model, row=row, varied=key, value=v,
                         t_acq_s=p.t_acq_s, background_rate_hz=p.ground.background_rate_hz,
                         n_sigma=p.n_sigma, **shadow_stats(s)))

    def fr(model, key):
        vals = dict((r[1], r[2]) for r in ROWS)[key]
        return np.array([shadows[(model, key, v)].fraction for v in vals])

    # ------------------------------------------------------------ drawing
    plt = pyplot()
    panels = [("paper", r, key, vals) for r, key, vals in ROWS] + \
        [("physical", "background noise", "background_rate_hz", ROWS[1][2])]
    fig, axes = plt.subplots(len(panels), 3, figsize=(8.4, 11.6))
    ext = (-30, 30, -27, 27)
    for i, (model, row, key, vals) in enumerate(panels):
        for j, v in enumerate(vals):
            ax = axes[i, j]
            draw_outlines(ax, ext)
            s = shadows[(model, key, v)]
            draw_cells(ax, s.latitude_deg[~s.passed], s.longitude_deg[~s.passed],
                       color="#b9d7ee", grid_step_deg=step, zorder=1)
            draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed],
                       color="#1f4e9c" if model == "paper" else "#b5401b", grid_step_deg=step)
            ax.plot(0.0, 0.0, "+", color="k", ms=6, zorder=6)
            other = shadows[("physical" if model == "paper" else "paper", key, v)].fraction
            ax.set_title(f"{_label(key, v)}: fraction {s.fraction:.2f}\n"
                         f"({'physical' if model == 'paper' else 'paper'} model: {other:.2f})",
                         fontsize=8)
            if j:
                ax.set_ylabel("")
            if i < len(panels) - 1:
                ax.set_xlabel("")
        fixed = ", ".join(_label(k, BASE[k]) for k in ("t_acq_s", "background_rate_hz",
                                                        "n_sigma") if k != key)
        axes[i, 0].annotate(f"{row.capitalize()} ({model} model)\nfixed: {fixed}",
                            (0.0, 1.0), xycoords="axes fraction", xytext=(0, 28),
                            textcoords="offset points", fontsize=8.5, fontweight="bold",
                            va="bottom")
    from matplotlib.patches import Patch
    fig.legend(handles=[Patch(color="#b9d7ee", label="visibility shadow (test fails)"),
                        Patch(color="#1f4e9c", label="Bell shadow, paper model"),
                        Patch(color="#b5401b", label="Bell shadow, physical model")],
               loc="upper right", bbox_to_anchor=(0.98, 1.0), fontsize=7, ncol=1)
    fig.subplots_adjust(hspace=0.62, wspace=0.25, bottom=0.04, top=0.93)
    caption(fig, f"Single downlink, polar 500 km satellite overhead 0 N 0 E (+), 30 runs, "
                 f"{DARK_HZ:g} Hz dark counts at the satellite and the ground, 1e7 pairs/s, "
                 f"{step:g} deg cells. Blue / orange: the Bell test passes; light: visible "
                 "but fails. "
                 "Rows 1-3: paper accidental model (the paper's figure); row 4: the background "
                 "row in the physical model (1 ns window). 'fraction' = Bell-shadow area / "
                 "visibility-shadow area.")
    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(float(i), [shadows[("paper", key, v)]])
                     for i, (key, v) in enumerate((k, v) for _, k, vals in ROWS for v in vals)])

    # ------------------------------------------------------------ statements
    t_p, b_p, n_p = fr("paper", "t_acq_s"), fr("paper", "background_rate_hz"), \
        fr("paper", "n_sigma")
    t_y, b_y, n_y = fr("physical", "t_acq_s"), fr("physical", "background_rate_hz"), \
        fr("physical", "n_sigma")
    all_fr = np.array([r["fraction"] for r in rows])
    best = rows[int(np.argmax(all_fr))]
    statements = [
        Statement("The shadow grows (and fills in) as the acquisition time increases "
                  "(0.5, 1, 5 ms).",
                  f"fractions {_fmt(t_p)} (paper model), {_fmt(t_y)} (physical)",
                  bool(np.all(np.diff(t_p) > 0) and np.all(np.diff(t_y) > 0))),
        Statement("At 5 ms (1 sigma) the Bell shadow becomes equal to the visibility shadow.",
                  f"fraction at 5 ms {t_p[-1]:.2f} (paper), {t_y[-1]:.2f} (physical); "
                  f"largest of all {len(rows)} panels {best['fraction']:.2f} "
                  f"({best['accidental_model']}, {_label(best['varied'], best['value'])})",
                  bool(all_fr.max() > 0.98),
                  "docs/physics.md §8: near the horizon eta_zen^(sec z) removes the link, so no "
                  "amount of statistics fills the visibility shadow"),
        Statement("The shadow shrinks as the background grows (1, 10, 50 kHz).",
                  f"fractions {_fmt(b_p[::-1])} at 1, 10, 50 kHz (paper model)",
                  bool(np.all(np.diff(b_p) > 0))),
        Statement("At 1 kHz background the shadow equals the visibility shadow.",
                  f"fraction {b_p[-1]:.2f} (paper), {b_y[-1]:.2f} (physical)",
                  bool(b_p[-1] > 0.98), "as for 5 ms: the air mass caps the fraction"),
        Statement("(the physical model) background barely moves the shadow",
                  f"fractions {_fmt(b_y[::-1])} at 1, 10, 50 kHz (physical): spread "
                  f"{np.ptp(b_y):.3f} vs {np.ptp(b_p):.3f} in the paper model",
                  None,
                  "docs/physics.md §3.5: with a 1 ns window the noise accidentals are 1/100 of "
                  "the paper's 1/R time step; the paper's trend needs its accidental model"),
        Statement("A higher confidence level gives a smaller shadow (5, 3, 1 sigma).",
                  f"fractions {_fmt(n_p)} at 5, 3, 1 sigma (paper), {_fmt(n_y)} (physical)",
                  bool(np.all(np.diff(n_p) > 0) and np.all(np.diff(n_y) > 0))),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "Single-downlink Bell shadows (dark) inside the visibility shadow (light) of a "
                 "polar 500 km satellite overhead 0 N 0 E, against acquisition time, background "
                 "and confidence level; a fourth row repeats the background row in the "
                 "physical accidental model.",
                 params=dict(grid_step_deg=step, n_runs=30, dark_count_rate_hz=DARK_HZ,
                             sat_dark_count_rate_hz=DARK_HZ, source_rate_hz=1e7,
                             altitude_m=500e3, subsatellite_deg=[0.0, 0.0], base=BASE,
                             rows={r: dict(varied=k, values=list(v)) for r, k, v in ROWS},
                             accidental_models=["paper", "physical"], engine="monte_carlo"),
                 data=dict(panels=rows,
                           fractions={m: {k: fr(m, k) for _, k, _ in ROWS}
                                      for m in ("paper", "physical")},
                           max_fraction=float(all_fr.max())),
                 statements=statements)
    return ctx.save(out, fig, rrd)
