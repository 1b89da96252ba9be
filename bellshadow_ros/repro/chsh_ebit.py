"""``fig:CHSHvEbit``: the CHSH value and the ebit rate, each normalised, along the pass of
``fig:CHSHstds`` (NYC's zenith, 1 ms, 25 kHz background, 100 Hz dark counts), with the
interval where the Bell test passes at 1 sigma shaded."""

from __future__ import annotations

import numpy as np

from .chsh_series import MODELS, TWO_SQRT2, intervals, pass_data
from .common import Figure, Statement, caption, pyplot

NAME = "CHSHvEbit"
PAPER_LABEL = "fig:CHSHvEbit"
TITLE = "CHSH value and ebit rate, normalised, over the NYC-zenith pass"


def _model_stats(d, m) -> dict:
    t, el, step = d["t_s"], d["elevation_deg"], d["step_s"]
    ebit = m["ebit_rate_hz"]
    peak = float(ebit.max())
    ps = m["passed_1sigma"]
    visible = el >= 0
    ivs = intervals(t, ps, step)
    first, last = (float(t[ps][0]), float(t[ps][-1])) if ps.any() else (np.nan, np.nan)
    # the ebit rate at the outer edges of the passing span, and the lowest at which any test
    # passes / the highest at which a test fails
    edge = ebit[(t == first) | (t == last)]
    failed_defined = ~ps & visible
    span = (t >= first) & (t <= last)
    return dict(
        ebit_peak_hz=peak, t_ebit_peak_s=float(t[np.argmax(ebit)]),
        t_s_peak_s=float(t[np.nanargmax(np.convolve(np.nan_to_num(m["s_mean"]),
                                                    np.ones(11) / 11, "same"))]),
        pass_first_s=first, pass_last_s=last, pass_span_s=last - first + step,
        n_intervals=len(ivs),
        passing_fraction_of_visible=float(ps.sum() / visible.sum()),
        ebit_at_pass_edges_hz=float(edge.min()) if edge.size else np.nan,
        ebit_at_pass_edges_rel=float(edge.min() / peak) if edge.size else np.nan,
        ebit_min_passing_hz=float(ebit[ps].min()) if ps.any() else np.nan,
        ebit_max_failing_hz=float(ebit[failed_defined].max()),
        ebits_per_run_at_edge=float(edge.min() * 1e-3) if edge.size else np.nan,
        noise_b_hz=float(np.ravel(d["noise_b_hz"])[0]),
        fails_inside_span=int((~ps & span).sum()),
        time_ebit_above_1khz_s=float((ebit >= 1e3).sum() * step),
        passing_s=float(ps.sum() * step),
        ebit_visible_time_above_edge_s=float((ebit >= edge.min()).sum() * step)
        if edge.size else np.nan,
    )


def make(ctx) -> Figure:
    d = pass_data(ctx, NAME)
    t, step = d["t_s"], d["step_s"]
    stats = {mo: _model_stats(d, d["models"][mo]) for mo in MODELS}
    ebit = d["models"]["paper"]["ebit_rate_hz"]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    pm, qm = d["models"]["paper"], d["models"]["physical"]
    for i, (a, b) in enumerate(intervals(t, pm["passed_1sigma"], step)):
        ax.axvspan(a, b, color="#cfe0f0", lw=0, zorder=0,
                   label="test passes at 1 sigma (paper model)" if i == 0 else None)
    for i, (a, b) in enumerate(intervals(t, qm["passed_1sigma"], step)):
        ax.axvspan(a, b, ymin=0.955, ymax=1.0, color="tab:orange", lw=0, zorder=1,
                   label="passes at 1 sigma (physical model)" if i == 0 else None)
    ax.plot(t, ebit / ebit.max(), "-", color="tab:blue", lw=1.4, zorder=3,
            label=f"ebit rate / peak ({ebit.max() / 1e3:.0f} kHz)")
    ax.plot(t, pm["s_mean"] / TWO_SQRT2, ".", color="k", ms=2.0, zorder=4,
            label="S_mean / 2 sqrt2 (paper model)")
    ax.plot(t, qm["s_mean"] / TWO_SQRT2, ".", color="tab:orange", ms=1.2, alpha=0.6, zorder=3,
            label="S_mean / 2 sqrt2 (physical model)")
    ax.axhline(2.0 / TWO_SQRT2, color="0.3", ls="--", lw=0.8)
    ax.text(t[0] + 5, 2.0 / TWO_SQRT2 + 0.015, "S = 2", fontsize=7, color="0.3")
    s = stats["paper"]
    for x in (s["pass_first_s"], s["pass_last_s"]):
        ax.axvline(x, color="tab:blue", lw=0.6, ls=":")
    ax.annotate(f"ebit rate at the pass edge:\n{s['ebit_at_pass_edges_hz'] / 1e3:.0f} kHz "
                f"= {100 * s['ebit_at_pass_edges_rel']:.1f} % of peak",
                (s["pass_last_s"], s["ebit_at_pass_edges_rel"]), xytext=(45, -30),
                textcoords="offset points", fontsize=7,
                arrowprops=dict(arrowstyle="->", lw=0.6))
    ax.set_ylim(-0.3, 1.12)
    ax.set_xlim(t[0] - step, t[-1] + step)
    ax.set_xlabel("time since 2026-06-21 00:00 UTC (s)")
    ax.set_ylabel("normalised value")
    ax.legend(loc="lower center", ncol=2, fontsize=6.5, frameon=True, framealpha=0.9)
    ax.set_title("Single downlink to NYC, 1 ms runs, 30 runs, 25 kHz background", loc="left")
    caption(fig, "Ebit rate: the true coincidence rate R eta_sat eta_NYC (the same in both "
                 "models), divided by its peak; S_mean divided by 2 sqrt2 (gaps: tests with a "
                 "run lacking S). Shaded: the Bell test passes at 1 sigma (paper model); orange "
                 f"bar at the top: the same for the physical model. One test every {step:g} s.")

    p, q = stats["paper"], stats["physical"]
    statements = [
        Statement("Directly underneath the satellite the ebit rate and the Bell violation peak "
                  "together.",
                  f"ebit rate peaks at t = {p['t_ebit_peak_s']:.0f} s "
                  f"({p['ebit_peak_hz'] / 1e3:.0f} kHz); smoothed S_mean peaks at "
                  f"{p['t_s_peak_s']:.0f} s (paper), {q['t_s_peak_s']:.0f} s (physical); "
                  f"culmination {d['culmination_s']:.0f} s",
                  bool(abs(p["t_ebit_peak_s"] - d["culmination_s"]) < 2 * step + 1
                       and abs(p["t_s_peak_s"] - d["culmination_s"]) < 60),
                  "physical: S is flat (~2.8) over the pass, so its maximum is ill-defined"),
        Statement("Some ebit rate is not enough for a Bell violation (the tails of the curve).",
                  f"paper model: at least one ebit per 1 ms run (>= 1 kHz) for "
                  f"{p['time_ebit_above_1khz_s']:.0f} s of the pass, but the test passes for only "
                  f"{p['passing_s']:.0f} s ({100 * p['passing_fraction_of_visible']:.0f} % of the "
                  f"visible pass); at the passing span's edges the ebit rate is still "
                  f"{p['ebit_at_pass_edges_hz'] / 1e3:.0f} kHz "
                  f"({100 * p['ebit_at_pass_edges_rel']:.1f} % of peak, "
                  f"{p['ebits_per_run_at_edge']:.0f} ebits per 1 ms run) against "
                  f"{p['noise_b_hz'] / 1e3:.1f} kHz of noise at NYC",
                  bool(p["passing_s"] < 0.6 * p["time_ebit_above_1khz_s"]
                       and p["ebit_at_pass_edges_hz"] > p["noise_b_hz"])),
        Statement("(not stated) the passing interval vs where the ebit rate exceeds its value "
                  "at the pass edge.",
                  "; ".join(f"{mo}: passing span {s['pass_first_s']:.0f}-{s['pass_last_s']:.0f} s "
                            f"({s['pass_span_s']:.0f} s, {s['n_intervals']} interval(s), "
                            f"{s['fails_inside_span']} failed tests inside), ebit rate above its "
                            f"edge value for {s['ebit_visible_time_above_edge_s']:.0f} s; "
                            f"lowest passing ebit rate {s['ebit_min_passing_hz'] / 1e3:.1f} kHz, "
                            f"highest failing {s['ebit_max_failing_hz'] / 1e3:.1f} kHz"
                            for mo, s in stats.items()), None,
                  "the ebit rate at which tests start failing overlaps the one at which they "
                  "still pass: finite statistics make the edge fuzzy"),
        Statement("(not stated) the two accidental models",
                  f"the physical model passes down to {q['ebit_min_passing_hz'] / 1e3:.1f} kHz "
                  f"of ebits, the paper model only down to {p['ebit_min_passing_hz'] / 1e3:.1f} "
                  f"kHz; passing {100 * q['passing_fraction_of_visible']:.0f} % vs "
                  f"{100 * p['passing_fraction_of_visible']:.0f} % of the visible pass",
                  None, "docs/physics.md §3.5: the paper model's noise accidentals are R tau_c "
                        "= 100x stronger"),
    ]
    data = dict(t_s=t, elevation_deg=d["elevation_deg"], ebit_rate_hz=ebit,
                ebit_rate_norm=ebit / ebit.max(), culmination_s=d["culmination_s"],
                models={mo: dict(s_mean=m["s_mean"], s_norm=m["s_mean"] / TWO_SQRT2,
                                 passed_1sigma=m["passed_1sigma"],
                                 accidental_rate_hz=m["accidental_rate_hz"], **stats[mo])
                        for mo, m in d["models"].items()})
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "CHSH value and ebit rate, each normalised, over the NYC-zenith pass; shaded "
                 "where the Bell test passes at 1 sigma.",
                 params=dict(same_as="CHSHstds", t_acq_s=1e-3, n_runs=30, n_sigma=1.0,
                             background_rate_hz=25e3, dark_count_rate_hz=100.0,
                             sat_dark_count_rate_hz=100.0, step_s=step,
                             normalisation="ebit / peak, S / 2 sqrt 2",
                             accidental_models=list(MODELS)),
                 data=data, statements=statements)
    return ctx.save(out, fig, None)
