"""``fig:CHSHstds``: S_mean +- sigma_S of the single-downlink Bell test along one pass of a
polar 500 km satellite through New York's zenith at t ~ 4900 s (1 ms runs, 30 runs, 25 kHz
background and 100 Hz dark counts at the ground, 100 Hz dark counts at the satellite)."""

from __future__ import annotations

import numpy as np

from ..core.earth.geometry import enu_basis, geodetic_to_ecef
from ..core.earth.orbits import Constellation, polar_ring, timescale
from ..core.earth.passes import station_passes
from ..core.earth.stations import GroundStation
from ..core.earth.time import utc_to_unix_ns
from ..core.physics import scenarios
from ..core.physics.channel import Hardware
from ..core.physics.rates import coincidence_rates, expected_visibility
from ..core.shadow import ShadowParams, pair_series
from .common import NYC, Figure, Statement, caption, pyplot

NAME = "CHSHstds"
PAPER_LABEL = "fig:CHSHstds"
TITLE = "CHSH value and its 1-sigma spread over a pass through New York's zenith"

EPOCH_UTC = "2026-06-21T00:00:00Z"
#: When the pass culminates overhead NYC (the paper's t ~ 4900 s), s after the epoch.
T_ZENITH_S = 4900.0
#: A polar 500 km orbit whose sub-satellite point is NYC at T_ZENITH_S (northbound): found by
#: solving sub-satellite(T_ZENITH_S) = NYC for (RAAN, mean anomaly at the epoch) with
#: scipy.optimize.fsolve; make() re-checks the culmination with Skyfield's find_events.
RAAN_DEG = 215.67330
PHASE_DEG = 90.11249
ALTITUDE_M = 500e3
BACKGROUND_HZ = 25e3
DARK_HZ = 100.0
SAT_DARK_HZ = 100.0
T_ACQ_S = 1e-3
N_RUNS = 30
SIGMAS = (1.0, 3.0, 5.0)
MODELS = ("paper", "physical")
TWO_SQRT2 = 2.0 * np.sqrt(2.0)


def station() -> GroundStation:
    return GroundStation("nyc", *NYC, background_rate_hz=BACKGROUND_HZ,
                         dark_count_rate_hz=DARK_HZ)


def params(model: str) -> ShadowParams:
    # skip_below_probability 0: every test is drawn, also the hopeless ones at the pass
    # edges, so the figure shows their S (the verdict does not change: they fail).
    return ShadowParams(key_settings=False, t_acq_s=T_ACQ_S, n_runs=N_RUNS, n_sigma=1.0,
                        sat_dark_count_rate_hz=SAT_DARK_HZ, accidental_model=model,
                        skip_below_probability=0.0)


def orbit():
    return polar_ring(1, ALTITUDE_M, EPOCH_UTC, raan_deg=RAAN_DEG, phase_deg=PHASE_DEG)


def intervals(t, mask, step):
    """Contiguous runs of ``mask`` as [(t_start, t_end)], each sample covering +- step/2."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[cuts + 1]]
    ends = np.r_[idx[cuts], idx[-1]]
    return [(float(t[a] - step / 2), float(t[b] + step / 2)) for a, b in zip(starts, ends)]


def verdicts(s_mean, s_sigma, n_undefined, n_sigma):
    """The strict verdict at ``n_sigma`` (docs/physics.md §4) from a series' numbers."""
    with np.errstate(invalid="ignore"):
        return (n_undefined == 0) & np.isfinite(s_mean) & (s_mean - n_sigma * s_sigma >= 2.0)


def pass_data(ctx, name: str = NAME) -> dict:
    """Every number of the NYC-zenith pass: geometry, ebit rate, both models' Bell tests."""
    step = 1.0 if ctx.quick else 0.25
    sats = orbit()
    nyc = station()
    passes = station_passes(sats, nyc, EPOCH_UTC, 2 * T_ZENITH_S)
    t_epoch = utc_to_unix_ns(EPOCH_UTC)
    rel = [((utc_to_unix_ns(p.rise_utc) - t_epoch) / 1e9,
            (utc_to_unix_ns(p.culmination_utc) - t_epoch) / 1e9,
            (utc_to_unix_ns(p.set_utc) - t_epoch) / 1e9, p.max_elevation_deg) for p in passes]
    rise, culm, set_, max_el = min(rel, key=lambda r: abs(r[1] - T_ZENITH_S))
    t = np.arange(np.ceil(rise / step) * step, set_, step)
    st = Constellation(sats).at(timescale().utc(2026, 6, 21, 0, 0, t))
    pos, vel = st.position_ecef_m[0], st.velocity_ecef_mps[0]
    lat, lon = np.radians(NYC[0]), np.radians(NYC[1])
    g = np.asarray(geodetic_to_ecef(lat, lon, 0.0), float)
    up = np.asarray(enu_basis(lat, lon), float)[2]
    d = pos - g
    rng_m = np.linalg.norm(d, axis=1)
    el = np.arcsin(np.clip(d @ up / rng_m, -1, 1))
    zen = np.clip(0.5 * np.pi - el, 0.0, 0.5 * np.pi)
    hw = Hardware()
    b = scenarios.single_downlink(rng_m, zen, hw, BACKGROUND_HZ, DARK_HZ)
    b = b._replace(noise_a_hz=np.full_like(rng_m, SAT_DARK_HZ))
    out = dict(t_s=t, elevation_deg=np.degrees(el), range_km=rng_m / 1e3, step_s=step,
               rise_s=rise, culmination_s=culm, set_s=set_, max_elevation_deg=max_el,
               eta_a=b.eta_a, eta_b=b.eta_b, noise_b_hz=b.noise_b_hz, models={})
    for model in ctx.bar(MODELS, f"{name}: accidental models"):
        r = coincidence_rates(b.eta_a, b.eta_b, b.noise_a_hz, b.noise_b_hz,
                              hw.source_rate_hz, params(model).coincidence_window_s, model)
        vis = expected_visibility(r)
        res = pair_series(ctx.rng(name, model), "single_downlink", pos, vel, nyc, params(model))
        nu = res["n_undefined"]
        defined = nu == 0
        s_mean = np.where(defined, res["s_mean"], np.nan)
        s_sigma = np.where(defined, res["s_sigma"], np.nan)
        v = {f"passed_{k:g}sigma": verdicts(s_mean, s_sigma, nu, k) for k in SIGMAS}
        assert np.array_equal(v["passed_1sigma"], res["passed"] & defined)
        out["models"][model] = dict(
            s_mean=s_mean, s_sigma=s_sigma, n_undefined=nu, defined=defined,
            coincidences_per_run=res["coincidences_per_run"], ebit_rate_hz=r.true_hz,
            accidental_rate_hz=r.accidental_hz, expected_visibility=vis,
            expected_s=TWO_SQRT2 * vis, **v)
    return out


def _spans(ax, t, mask, step, label=None, **kw):
    for i, (a, b) in enumerate(intervals(t, mask, step)):
        ax.axvspan(a, b, lw=0, label=label if i == 0 else None, **kw)


def make(ctx) -> Figure:
    d = pass_data(ctx)
    t, step, el = d["t_s"], d["step_s"], d["elevation_deg"]
    ic = int(np.argmax(el))
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    shades = {1.0: "#d6e4f0", 3.0: "#9ebfdc", 5.0: "#5b8fc0"}
    stats = {}
    for ax, model in zip(axes, MODELS):
        m = d["models"][model]
        for k in SIGMAS:
            _spans(ax, t, m[f"passed_{k:g}sigma"], step, color=shades[k], zorder=0,
                   label=f"passes at {k:g} sigma")
        ax.errorbar(t, m["s_mean"], yerr=m["s_sigma"], fmt="none", ecolor="red", elinewidth=0.6,
                    alpha=0.8, zorder=2, label="+- sigma_S (30 runs)")
        ax.plot(t, m["s_mean"], ".", color="k", ms=1.8, zorder=3, label="S_mean (30 runs)")
        ax.plot(t, m["expected_s"], "--", color="tab:green", lw=0.9, zorder=4,
                label="2 sqrt2 x expected visibility")
        ax.axhline(2.0, color="0.3", ls="--", lw=0.8)
        ax.axhline(TWO_SQRT2, color="0.3", ls=":", lw=0.8)
        ax.text(t[0] + 5, 2.03, "S = 2", fontsize=7, color="0.3", va="bottom")
        ax.text(t[0] + 5, TWO_SQRT2 + 0.03, "2 sqrt2", fontsize=7, color="0.3", va="bottom")
        undef = ~m["defined"]
        ax.plot(t[undef], np.full(undef.sum(), -1.15), "|", color="tab:purple", ms=4,
                label="undefined test (a run without S)")
        ax.set_ylim(-1.3, 4.8)
        ax.set_ylabel("CHSH S")
        ax.set_title(f"{model} accidental model", loc="left")
        ax.legend(loc="upper left", ncol=3, fontsize=6.2, frameon=True, framealpha=0.9)
        stats[model] = _stats(d, m)
    axes[-1].set_xlabel("time since 2026-06-21 00:00 UTC (s)")
    for ax in axes:
        ax.axvline(t[ic], color="0.5", lw=0.6, ls="-.")
    axes[0].annotate(f"culmination, {d['max_elevation_deg']:.1f} deg elevation",
                     (t[ic], 3.25), xytext=(4, 0), textcoords="offset points", fontsize=7,
                     color="0.3")
    axes[0].set_xlim(t[0] - step, t[-1] + step)
    caption(fig, f"Single downlink, polar 500 km orbit through NYC's zenith at t = "
                 f"{t[ic]:.0f} s; ground station at NYC: 25 kHz background, 100 Hz dark counts; "
                 f"100 Hz dark counts at the satellite; t_acq = 1 ms, 30 runs per test, one test "
                 f"every {step:g} s. Shading: the test passes at 1, 3, 5 sigma (light to dark). "
                 "Gaps: tests with a run lacking S (strict rule).")

    p, q = stats["paper"], stats["physical"]
    statements = [
        Statement("The pass culminates at New York's zenith at t ~ 4900 s.",
                  f"max elevation {d['max_elevation_deg']:.2f} deg at t = {d['culmination_s']:.0f} "
                  f"s; visible {d['rise_s']:.0f}-{d['set_s']:.0f} s "
                  f"({d['set_s'] - d['rise_s']:.0f} s)",
                  bool(d["max_elevation_deg"] > 89.0 and abs(d["culmination_s"] - 4900) < 30),
                  "orbit chosen so (RAAN, phase) put the sub-satellite point on NYC at 4900 s"),
        Statement("S peaks at culmination, near 2 sqrt 2 x the coincidence visibility.",
                  "; ".join(f"{mo}: peak S_mean (median of the 20 s around culmination) "
                            f"{s['s_peak']:.3f} vs 2 sqrt2 V = {s['s_expected_peak']:.3f}"
                            for mo, s in stats.items()),
                  bool(all(abs(s["s_peak"] - s["s_expected_peak"]) < 0.1
                           for s in stats.values()))),
        Statement("sigma_S is smallest at culmination and grows towards the pass edges.",
                  "; ".join(f"{mo}: median sigma {s['sigma_high']:.3f} above 60 deg, "
                            f"{s['sigma_low']:.3f} at 10-30 deg elevation"
                            for mo, s in stats.items()),
                  bool(all(s["sigma_low"] > 2 * s["sigma_high"] for s in stats.values()))),
        Statement("The test passes at 1 sigma around culmination (S_mean - sigma >= 2).",
                  "; ".join(f"{mo}: main interval {s['main_1'][0]:.0f}-{s['main_1'][1]:.0f} s "
                            f"({s['main_1_len']:.0f} s, elevation >= {s['el_min_pass']:.0f} deg), "
                            f"{s['n_int_1']} interval(s), {s['passing_1_s']:.0f} s passing in all"
                            for mo, s in stats.items()),
                  bool(p["main_1_len"] > 0 and q["main_1_len"] > 0),
                  "the two models differ: the paper model's noise accidentals are 100x "
                  "stronger (docs/physics.md §3.5), so its interval is shorter"),
        Statement("Higher confidence, shorter interval: 1 sigma > 3 sigma > 5 sigma shading.",
                  "; ".join(f"{mo}: passing {s['passing_1_s']:.0f} / {s['passing_3_s']:.0f} / "
                            f"{s['passing_5_s']:.0f} s" for mo, s in stats.items()),
                  bool(all(s["passing_1_s"] > s["passing_3_s"] > s["passing_5_s"] > 0
                           for s in stats.values()))),
        Statement("(not stated) tests without S near the horizon are gaps, not S = 4.",
                  "; ".join(f"{mo}: {s['n_undefined_tests']} of {t.size} tests undefined, all "
                            f"below {s['el_max_undefined']:.0f} deg elevation"
                            for mo, s in stats.items()), None,
                  "strict rule (docs/physics.md §4): a run with an empty setting pair has no S"),
    ]
    data = dict(t_s=t, elevation_deg=el, range_km=d["range_km"],
                culmination_s=d["culmination_s"], max_elevation_deg=d["max_elevation_deg"],
                rise_s=d["rise_s"], set_s=d["set_s"],
                models={mo: dict(s_mean=m["s_mean"], s_sigma=m["s_sigma"],
                                 n_undefined=m["n_undefined"],
                                 expected_visibility=m["expected_visibility"],
                                 **{f"passed_{k:g}sigma": m[f"passed_{k:g}sigma"]
                                    for k in SIGMAS},
                                 **{k: v for k, v in stats[mo].items()})
                        for mo, m in d["models"].items()})
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "S_mean +- sigma_S along a pass through NYC's zenith, single downlink, with "
                 "the intervals where the test passes at 1, 3 and 5 sigma.",
                 params=dict(epoch_utc=EPOCH_UTC, raan_deg=RAAN_DEG, phase_deg=PHASE_DEG,
                             altitude_m=ALTITUDE_M, t_acq_s=T_ACQ_S, n_runs=N_RUNS,
                             background_rate_hz=BACKGROUND_HZ, dark_count_rate_hz=DARK_HZ,
                             sat_dark_count_rate_hz=SAT_DARK_HZ, step_s=step,
                             source_rate_hz=1e7, accidental_models=list(MODELS),
                             engine="monte_carlo (pair_series)"),
                 data=data, statements=statements)
    return ctx.save(out, fig, None)


def _stats(d, m) -> dict:
    t, step, el = d["t_s"], d["step_s"], d["elevation_deg"]
    near = np.abs(t - d["culmination_s"]) <= 10.0
    hi, lo = el > 60, (el > 10) & (el < 30)
    out = dict(s_peak=float(np.nanmedian(m["s_mean"][near])),
               s_expected_peak=float(np.max(m["expected_s"])),
               sigma_high=float(np.nanmedian(m["s_sigma"][hi])),
               sigma_low=float(np.nanmedian(m["s_sigma"][lo])),
               n_undefined_tests=int((~m["defined"]).sum()),
               el_max_undefined=float(el[~m["defined"]].max()) if (~m["defined"]).any()
               else float("nan"))
    for k in SIGMAS:
        ivs = intervals(t, m[f"passed_{k:g}sigma"], step)
        out[f"passing_{k:g}_s"] = float(m[f"passed_{k:g}sigma"].sum() * step)
        if k == 1.0:
            out["n_int_1"] = len(ivs)
            main = max(ivs, key=lambda iv: iv[1] - iv[0]) if ivs else (np.nan, np.nan)
            out["main_1"] = main
            out["main_1_len"] = float(main[1] - main[0]) if ivs else 0.0
            ps = m["passed_1sigma"]
            out["el_min_pass"] = float(el[ps].min()) if ps.any() else float("nan")
            out["first_pass_s"] = float(t[ps][0]) if ps.any() else float("nan")
            out["last_pass_s"] = float(t[ps][-1]) if ps.any() else float("nan")
    return out
