"""``fig:NYC_qkd_network``: S_mean - sigma_S and the QBER of the double downlink NYC-DC and
NYC-Boston over 50,000 s of one polar 500 km satellite (the default config's orbit; 10 ms
runs, 30 runs, 10 kHz background at every station), with the peaks zoomed in."""

from __future__ import annotations

import numpy as np

from ..core.earth.orbits import Constellation, polar_ring, timescale
from ..core.earth.passes import common_windows, station_passes
from ..core.earth.stations import GroundStation
from ..core.earth.time import utc_to_unix_ns
from ..core.shadow import ShadowParams, pair_series
from .common import BOSTON, NYC, WASHINGTON_DC, Figure, Statement, caption, pyplot

NAME = "NYC_qkd_network"
PAPER_LABEL = "fig:NYC_qkd_network"
TITLE = "NYC-DC and NYC-Boston: S_mean - sigma_S and QBER over 50,000 s"

EPOCH_UTC = "2026-06-21T00:00:00Z"
RAAN_DEG, PHASE_DEG = 197.0, 12.2          # the default config's orbit
SPAN_S = 50_000.0                          # the paper's plotted span
DAY_S = 86_400.0                           # peaks are also counted over a whole day
T_ACQ_S = 1e-2
BACKGROUND_HZ = 1e4
QBER_MAX = 0.11
MODELS = ("paper", "physical")
PAIRS = {"dc": ("Washington DC", WASHINGTON_DC), "boston": ("Boston", BOSTON)}
#: a common window is a passing peak when its tests pass for at least this long
PEAK_MIN_PASS_S = 10.0


def params(model: str) -> ShadowParams:
    return ShadowParams(key_settings=False, t_acq_s=T_ACQ_S, n_runs=30, n_sigma=1.0,
                        accidental_model=model,
                        skip_below_probability=0.0)


def _rel_s(utc: str) -> float:
    return (utc_to_unix_ns(utc) - utc_to_unix_ns(EPOCH_UTC)) / 1e9


def _smooth(x, k):
    """Running mean over ``k`` samples, ignoring NaN (NaN where none is finite)."""
    ok = np.isfinite(x)
    w = np.ones(k)
    num = np.convolve(np.where(ok, x, 0.0), w, "same")
    den = np.convolve(ok.astype(float), w, "same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def series(ctx, name=NAME) -> dict:
    """Both pairs' double-downlink and QBER series in every common window of one day."""
    step = 5.0 if ctx.quick else 1.0
    sats = polar_ring(1, 500e3, EPOCH_UTC, raan_deg=RAAN_DEG, phase_deg=PHASE_DEG)
    con = Constellation(sats)
    ts = timescale()
    nyc = GroundStation("nyc", *NYC, background_rate_hz=BACKGROUND_HZ)
    p_nyc = station_passes(sats, nyc, EPOCH_UTC, DAY_S)
    out = dict(step_s=step, pairs={})
    for key, (label, city) in ctx.bar(PAIRS.items(), f"{name}: pairs"):
        other = GroundStation(key, *city, background_rate_hz=BACKGROUND_HZ)
        wins = [(_rel_s(a), _rel_s(b)) for _, a, b in
                common_windows(p_nyc, station_passes(sats, other, EPOCH_UTC, DAY_S))]
        t = np.concatenate([np.arange(np.ceil(a / step) * step, b, step) for a, b in wins])
        win = np.concatenate([np.full(np.arange(np.ceil(a / step) * step, b, step).size, i)
                              for i, (a, b) in enumerate(wins)])
        st = con.at(ts.utc(2026, 6, 21, 0, 0, t))
        pos, vel = st.position_ecef_m[0], st.velocity_ecef_mps[0]
        models = {}
        for model in MODELS:
            p = params(model)
            r = pair_series(ctx.rng(name, key, model, "bell"), "double_downlink", pos, vel,
                            other, p, station_a=nyc)
            q = pair_series(ctx.rng(name, key, model, "qber"), "qber", pos, vel, other, p,
                            station_a=nyc)
            defined = (r["n_undefined"] == 0) & r["visible"]
            margin = np.where(defined, r["margin"], np.nan)
            qber = np.where(q["visible"], q["qber"], np.nan)
            passed = r["passed"] & defined
            s_sigma = np.where(defined, r["s_sigma"], np.nan)
            models[model] = dict(margin=margin, s_sigma=s_sigma, passed=passed, qber=qber,
                                 **_peaks(t, win, wins, passed, margin, s_sigma, qber, step))
        out["pairs"][key] = dict(label=label, t_s=t, window=win, windows=wins, models=models)
    return out


def _peaks(t, win, wins, passed, margin, s_sigma, qber, step) -> dict:
    pass_s = np.array([passed[win == i].sum() * step for i in range(len(wins))])
    peak = pass_s >= PEAK_MIN_PASS_S
    any_pass = pass_s > 0
    in_span = np.array([a < SPAN_S for a, _ in wins])
    steady = passed & np.roll(passed, 1) & np.roll(passed, -1)
    with np.errstate(invalid="ignore"):
        steady_ok = float((qber[steady] < QBER_MAX).mean()) if steady.any() else np.nan
    # per peak: when S - sigma is largest and QBER smallest (running means over ~60 s)
    k = max(3, int(round(60.0 / step)) | 1)
    ms, qs = _smooth(margin, k), _smooth(qber, k)
    extrema = []
    for i in np.flatnonzero(peak):
        sel = win == i
        extrema.append(dict(window=int(i), t_max_margin_s=float(t[sel][np.nanargmax(ms[sel])]),
                            t_min_qber_s=float(t[sel][np.nanargmin(qs[sel])]),
                            max_margin=float(np.nanmax(margin[sel])),
                            min_qber=float(np.nanmin(qber[sel]))))
    ok = np.isfinite(qber) & np.isfinite(margin)
    from scipy.stats import spearmanr
    rho = float(spearmanr(s_sigma[ok], qber[ok])[0]) if ok.sum() > 3 else np.nan
    fluct = dict(sigma_qber_spearman=rho, n_sigma_qber=int(ok.sum()),
                 qber_where_passing_median=float(np.nanmedian(qber[passed]))
                 if passed.any() else np.nan,
                 qber_where_failing_median=float(np.nanmedian(qber[ok & ~passed]))
                 if (ok & ~passed).any() else np.nan)
    return dict(pass_s_per_window=pass_s, peak_windows=np.flatnonzero(peak),
                n_peaks_span=int((peak & in_span).sum()), n_peaks_day=int(peak.sum()),
                n_windows_any_pass_day=int(any_pass.sum()), n_windows_day=len(wins),
                n_windows_span=int(in_span.sum()),
                n_steady=int(steady.sum()), steady_qber_below_fraction=steady_ok,
                peak_extrema=extrema, **fluct)


def _inset_window(m, wins, which):
    peaks = [i for i in m["peak_windows"] if wins[i][0] < SPAN_S]
    if not peaks:
        return None
    return peaks[-1] if which == "rightmost" else peaks[len(peaks) // 2]


def make(ctx) -> Figure:
    d = series(ctx)
    step = d["step_s"]
    plt = pyplot()
    fig, axes = plt.subplots(4, 2, figsize=(9.0, 10.0),
                             gridspec_kw=dict(height_ratios=[1, 1, 1, 1], hspace=0.55))
    colors = {"paper": "k", "physical": "tab:orange"}
    insets = {}
    for col, (key, which) in enumerate((("dc", "rightmost"), ("boston", "middle"))):
        pr = d["pairs"][key]
        t, win, wins = pr["t_s"], pr["window"], pr["windows"]
        pm = pr["models"]["paper"]
        iw = _inset_window(pm, wins, which)
        insets[key] = iw
        span = t < SPAN_S
        a0, a1, a2, a3 = axes[:, col]
        a0.plot(t[span], pm["margin"][span], ".", ms=1.5, color="k")
        a0.axhline(2.0, color="red", ls="--", lw=0.9)
        a0.set_ylabel("S_mean - sigma_S")
        a0.set_title(f"NYC-{pr['label']} (paper model): {pm['n_peaks_span']} passing "
                     "peak(s)", loc="left")
        a2.plot(t[span], 100 * pm["qber"][span], ".", ms=1.5, color="tab:blue")
        a2.axhline(100 * QBER_MAX, color="red", ls="--", lw=0.9)
        a2.set_ylabel("QBER (%)")
        a2.set_ylim(0, 60)
        a2.set_title(f"NYC - {pr['label']}: QBER (paper model)", loc="left")
        for a in (a0, a2):
            a.set_xlim(0, SPAN_S)
            a.set_xlabel("time since 2026-06-21 00:00 UTC (s)")
            if iw is not None:
                a.axvspan(*wins[iw], color="gold", alpha=0.5, lw=0)
        a0.set_ylim(-2.5, 3.2)
        if iw is not None:
            sel = win == iw
            for model in MODELS:
                m = pr["models"][model]
                a1.plot(t[sel], m["margin"][sel], ".", ms=2.2, color=colors[model],
                        label=f"{model} model")
                a3.plot(t[sel], 100 * m["qber"][sel], ".", ms=2.2, color=colors[model],
                        label=f"{model} model")
            a1.axhline(2.0, color="red", ls="--", lw=0.9)
            a3.axhline(100 * QBER_MAX, color="red", ls="--", lw=0.9, label="11 %")
            a1.set_ylim(-2.5, 3.2)
            a3.set_ylim(0, 60)
            ex = [e for e in pm["peak_extrema"] if e["window"] == iw][0]
            for a in (a1, a3):
                a.axvline(ex["t_max_margin_s"], color="0.4", lw=0.6, ls=":")
                a.set_xlabel("time since 2026-06-21 00:00 UTC (s)")
                a.set_xlim(*wins[iw])
            a1.set_title(f"zoom ({which} peak, gold): S_mean - sigma_S", loc="left")
            a3.set_title(f"zoom ({which} peak, gold): QBER", loc="left")
            a1.set_ylabel("S_mean - sigma_S")
            a3.set_ylabel("QBER (%)")
            a1.legend(loc="lower center", fontsize=6.5, ncol=2, frameon=True)
            a3.legend(loc="upper center", fontsize=6.5, ncol=3, frameon=True)
    fig.subplots_adjust(bottom=0.06, top=0.97)
    caption(fig, "Double downlink from one polar 500 km satellite (the default orbit), NYC the "
                 f"reference; 10 ms runs, 30 runs per test, one test every {step:g} s while both "
                 "cities see the satellite (elsewhere S and QBER are undefined and not drawn); "
                 "10 kHz background and 100 Hz dark counts at every station. Red dashed: "
                 "S_mean - sigma_S = 2 (1-sigma violation) and QBER = 11 %. Gaps: tests with a "
                 "run lacking S. Dotted: the smoothed maximum of S_mean - sigma_S in the zoom.")

    stm = []
    pd = {k: d["pairs"][k]["models"] for k in PAIRS}
    stm.append(Statement(
        "S_mean - sigma_S >= 2 in two to three peaks during a 1-day simulation (per pair).",
        "; ".join(f"NYC-{k}: {pd[k][mo]['n_peaks_day']} peaks a day ({mo})"
                  for k in PAIRS for mo in MODELS)
        + f" [peak: a common window passing >= {PEAK_MIN_PASS_S:g} s]",
        bool(all(2 <= pd[k]["paper"]["n_peaks_day"] <= 3 for k in PAIRS)),
        "rests on the paper model; common visibility windows a day: "
        + ", ".join(f"NYC-{k} {pd[k]['paper']['n_windows_day']}" for k in PAIRS)))
    n_dc, n_bo = pd["dc"]["paper"]["n_peaks_span"], pd["boston"]["paper"]["n_peaks_span"]
    stm.append(Statement(
        "In the 50,000 s shown, NYC-DC share key twice and NYC-Boston thrice.",
        f"passing peaks in 50,000 s: NYC-DC {n_dc}, NYC-Boston {n_bo} (paper model); "
        f"{pd['dc']['physical']['n_peaks_span']}, {pd['boston']['physical']['n_peaks_span']} "
        "(physical)",
        bool(n_dc == 2 and n_bo == 3),
        "" if (n_dc == 2 and n_bo == 3) else
        "our orbit (the default config's, not the paper's unspecified epoch and node) gives "
        "different low passes; which marginal passes pass depends on their elevation"))
    stm.append(Statement(
        "QBER < 11 % wherever the Bell violation is strong and steady.",
        "; ".join(f"NYC-{k} ({mo}): {100 * pd[k][mo]['steady_qber_below_fraction']:.0f} % of "
                  f"{pd[k][mo]['n_steady']} steady passing tests have QBER < 11 %"
                  for k in PAIRS for mo in MODELS),
        bool(all(pd[k][mo]["steady_qber_below_fraction"] > 0.9 for k in PAIRS
                 for mo in MODELS)),
        "steady: the test and both neighbours pass"))
    stm.append(Statement(
        "Larger CHSH fluctuations go with a larger QBER (the tails of the peaks).",
        "; ".join(f"NYC-{k}: rank correlation of sigma_S with QBER "
                  f"{pd[k]['paper']['sigma_qber_spearman']:+.2f} over "
                  f"{pd[k]['paper']['n_sigma_qber']} tests; median QBER "
                  f"{100 * pd[k]['paper']['qber_where_passing_median']:.1f} % where the test "
                  f"passes, {100 * pd[k]['paper']['qber_where_failing_median']:.1f} % where it "
                  "fails" for k in PAIRS) + " (paper model)",
        bool(all(pd[k]["paper"]["sigma_qber_spearman"] > 0.3 for k in PAIRS)),
        "over the tests where both S (every run defined) and the QBER are defined"))
    ext = [(k, e) for k in PAIRS for e in pd[k]["paper"]["peak_extrema"]]
    lags = np.array([abs(e["t_max_margin_s"] - e["t_min_qber_s"]) for _, e in ext])
    stm.append(Statement(
        "Within a visibility period the maximum of S_mean - sigma_S coincides with the QBER "
        "minimum.",
        "; ".join(f"NYC-{k} peak at {e['t_max_margin_s']:.0f} s: QBER minimum "
                  f"{e['t_min_qber_s'] - e['t_max_margin_s']:+.0f} s away" for k, e in ext)
        + " (60 s running means)",
        bool(lags.size and (lags <= 60).all()),
        "both extremes are flat and noisy; coincidence is judged within one smoothing window"))
    stm.append(Statement(
        "(not stated) the two accidental models",
        "; ".join(f"NYC-{k}: passing {pd[k]['paper']['pass_s_per_window'].sum():.0f} s a day "
                  f"(paper) vs {pd[k]['physical']['pass_s_per_window'].sum():.0f} s (physical)"
                  for k in PAIRS), None,
        "docs/physics.md §3.5: the physical model's noise accidentals are 100x weaker"))

    data = dict(step_s=step, span_s=SPAN_S, inset_windows=insets, pairs={
        k: dict(label=pr["label"], t_s=pr["t_s"], window=pr["window"], windows=pr["windows"],
                models={mo: {kk: vv for kk, vv in m.items()} for mo, m in pr["models"].items()})
        for k, pr in d["pairs"].items()})
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "S_mean - sigma_S (top) and QBER (bottom) of NYC-DC and NYC-Boston over "
                 "50,000 s, with one peak of each zoomed in.",
                 params=dict(epoch_utc=EPOCH_UTC, raan_deg=RAAN_DEG, phase_deg=PHASE_DEG,
                             altitude_m=500e3, t_acq_s=T_ACQ_S, n_runs=30, n_sigma=1.0,
                             background_rate_hz=BACKGROUND_HZ, dark_count_rate_hz=100.0,
                             step_s=step, span_s=SPAN_S, peaks_counted_over_s=DAY_S,
                             peak_min_pass_s=PEAK_MIN_PASS_S, qber_max=QBER_MAX,
                             accidental_models=list(MODELS), reference="nyc"),
                 data=data, statements=stm)
    return ctx.save(out, fig, None)
