"""The Monte Carlo of a shadow: sample every pair's runs at count level and test them.

:func:`evaluate_pairs` takes a flat batch of (satellite, ground point) pairs, prescreens
them (:func:`.budget.pass_probability_bound`), draws the survivors' pair tables
(:func:`..physics.tables.sample_tables`) in chunks of at most ``max_elements`` table entries
and applies each scenario's verdict (Bell test, QBER, QCS precision).
"""

from __future__ import annotations

import numpy as np

from ..earth.geometry import up_vector
from ..physics import scenarios
from ..physics.bell import bell_test
from ..physics.rates import SwapBudget
from ..physics.scenarios import (
    QBER,
    QCS_PRECISION,
    REFERENCED,
    SINGLE_UPLINK,
    is_qcs,
)
from ..physics.tables import sample_swap_tables, sample_tables
from .budget import (
    Ends,
    budget_runs,
    budget_upper,
    pair_geometry,
    pass_probability_bound,
    reference_sun_background,
    run_offsets,
    scenario_budget,
    settings_of,
    sun_backgrounds,
    zenith,
)
from .params import ASYMPTOTIC, MONTE_CARLO, ShadowParams
from .tabulated import asymptotic_cells, tabulated_cells


def _test(rng, scenario, p: ShadowParams, budget):
    """Sample and test one chunk of per-run budgets; returns the BellTest (fields (B,))."""
    n = int(p.n_runs)
    settings = settings_of(scenario, p)
    kw = dict(source_rate_hz=p.hardware.source_rate_hz, coincidence_window_s=p.coincidence_window_s,
              accidental_model=p.accidental_model, per_run=True)
    n_sigma = p.n_sigma          # the scenario's (ShadowParams.for_scenario)
    if isinstance(budget, SwapBudget):
        tab = sample_swap_tables(rng, budget, p.t_acq_s, n, settings, **kw)
        return bell_test(tab, settings, n_sigma, p.t_acq_s)
    # the test needs each setting pair's equal- and opposite-outcome counts only
    tab = sample_tables(rng, budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
                        p.t_acq_s, n, settings, pairs=True, **kw)
    return bell_test(tab, settings, n_sigma, p.t_acq_s, pairs=True)


def sample_and_test(rng, scenario, p: ShadowParams, ends: Ends, ref_end):
    """Prescreen (:func:`pass_probability_bound` < ``p.skip_below_probability``: not sampled),
    then the Monte Carlo over the rest in chunks of at most ``p.max_elements`` table entries;
    with the tabulated engine, each cell's verdict drawn from its pass probability instead
    (:func:`tabulated_verdicts`)."""
    B = len(ends)
    out = {k: np.full(B, np.nan) for k in ("s_mean", "s_sigma", "qber", "coincidences_per_run")}
    out["n_undefined"] = np.full(B, -1, dtype=np.int64)
    out["n_key"] = np.zeros(B, dtype=np.int64)
    out["passed_test"] = np.zeros(B, dtype=bool)
    settings = settings_of(scenario, p)
    chunk = max(1, int(p.max_elements) // (int(p.n_runs) * settings.n_a * settings.n_b * 4))
    b2 = scenario_budget(scenario, p, ends, ref_end)
    n = int(p.n_runs)
    # every run's budget lies between the two (B, 2) ends and the mean counts rise with
    # each transmittance and noise rate, so the ends' maxima bound every run from above
    bound = pass_probability_bound(scenario, p, budget_upper(b2))
    sampled = bound >= p.skip_below_probability
    idx = np.flatnonzero(sampled)
    out["pass_probability"] = np.full(B, np.nan)
    if p.engine != MONTE_CARLO:
        out["pass_probability"][:] = 0.0
        tabulated_verdicts(rng, scenario, p, b2, idx, out)
        idx = idx[:0]
    for lo in range(0, idx.size, chunk):
        sel = idx[lo:lo + chunk]
        t = _test(rng, scenario, p, budget_runs(b2, sel, n))
        out["s_mean"][sel], out["s_sigma"][sel] = t.s_mean, t.s_sigma
        out["n_undefined"][sel], out["qber"][sel] = t.n_undefined, t.qber
        out["coincidences_per_run"][sel] = t.coincidences_per_run
        out["n_key"][sel] = t.n_key
        out["passed_test"][sel] = t.passed
    out["sampled"] = sampled
    out["pass_bound"] = bound
    return out


def tabulated_verdicts(rng, scenario, p: ShadowParams, b2, idx, out):
    """The tabulated engine (or the asymptotic: its verdict, S and sigma, no draw) on cells
    ``idx`` of the (B, 2) budget ``b2``: each cell's pass
    probability (:func:`.tabulated.tabulated_cells`, into ``out["pass_probability"]``), its
    verdict a Bernoulli draw of it (one uniform per cell, from ``rng``), and its expected
    coincidences per run; S, its sigma, the QBER and the undefined runs are not drawn (NaN,
    -1)."""
    n_sigma = p.n_sigma          # the scenario's (ShadowParams.for_scenario)
    chunk = 1 << 16
    for lo in range(0, idx.size, chunk):
        sel = idx[lo:lo + chunk]
        if p.engine == ASYMPTOTIC:
            a = asymptotic_cells(scenario, p, budget_runs(b2, sel, 2), n_sigma)
            out["pass_probability"][sel] = a["passed"]
            out["passed_test"][sel] = a["passed"]
            for k in ("s_mean", "s_sigma", "qber", "coincidences_per_run"):
                out[k][sel] = a[k]
            continue
        prob, coinc = tabulated_cells(scenario, p, budget_runs(b2, sel, 2), n_sigma)
        out["pass_probability"][sel] = prob
        out["coincidences_per_run"][sel] = coinc
        out["passed_test"][sel] = rng.random(sel.size) < prob


def qcs_precision_s(budget_at_t, range_rate_mps, p: ShadowParams):
    """Clock-sync precision ``t_bin`` (s) of single-uplink budgets: :func:`scenarios.qcs_time_bin_s`
    with the paper's eta_up (the product of both ends' transmittances)."""
    eta = np.asarray(budget_at_t.eta_a, float) * np.asarray(budget_at_t.eta_b, float)
    with np.errstate(over="ignore"):  # eta ~ 1e-300 near the horizon: t_bin = inf
        return scenarios.qcs_time_bin_s(range_rate_mps, eta, p.qcs_n_min,
                                        p.hardware.source_rate_hz)



def evaluate_pairs(rng, scenario, p, sat_pos, sat_vel, cell_pos, cell_lat_deg, cell_lon_deg,
                    ref=None, ref_index=None, backgrounds=None):
    """Monte Carlo over a flat batch of (satellite, ground point) pairs, chunked.

    ``sat_pos``/``sat_vel`` (B, 3); ``cell_*`` (B, ...); ``ref``: list of resolved references
    and ``ref_index`` (B,) which one each pair uses; ``backgrounds``: (cell, reference)
    background rates (B, 1) Hz, each or both None, in place of the ends' own (a series under
    the Sun).  Returns a dict of (B,) arrays.
    """
    B = sat_pos.shape[0]
    dts = run_offsets(p)
    needs_ref = scenario in REFERENCED
    c_rng, c_zen = np.zeros((B, 2)), np.zeros((B, 2))
    rr0 = np.zeros(B)
    r_rng = np.zeros((B, 2)) if needs_ref else None
    r_zen = np.zeros((B, 2)) if needs_ref else None
    ref_end = None
    if needs_ref:
        if len({r.end for r in ref}) > 1:
            raise ValueError("references with different ground hardware in one batch")
        ref_end = ref[0].end
    step = 1 << 15
    for lo in range(0, B, step):
        sl = slice(lo, min(B, lo + step))
        up = up_vector(np.radians(cell_lat_deg[sl]), np.radians(cell_lon_deg[sl]))
        rng_m, el, rr = pair_geometry(sat_pos[sl], sat_vel[sl], cell_pos[sl], up, dts)
        c_rng[sl], c_zen[sl] = rng_m[:, 1:], zenith(el[:, 1:], p.ground)
        rr0[sl] = rr[:, 0]
        if needs_ref:
            ri = ref_index[sl]
            for k in np.unique(ri):
                sel = np.flatnonzero(ri == k) + lo
                rpos, renu, rend = ref[k].position_m, ref[k].enu, ref[k].end
                m = sel.size
                g_rng, g_el, _ = pair_geometry(sat_pos[sel], sat_vel[sel],
                                           np.broadcast_to(rpos, (m, 3)),
                                           np.broadcast_to(renu, (m, 3, 3)), dts[1:])
                r_rng[sel], r_zen[sel] = g_rng, zenith(g_el, rend)
    ends = Ends(c_rng, c_zen, rr0, r_rng, r_zen)
    if backgrounds is not None:
        ends.cell_background_rate_hz, ends.ref_background_rate_hz = backgrounds
    elif p.sun_direction_ecef is not None:      # the Sun's background at every end
        up = up_vector(np.radians(cell_lat_deg), np.radians(cell_lon_deg))
        ends.cell_background_rate_hz = sun_backgrounds(p, up)[0]
        if needs_ref:
            ends.ref_background_rate_hz = np.concatenate(
                [reference_sun_background(p, r) for r in ref])[ref_index]
    out = sample_and_test(rng, scenario, p, ends, ref_end)
    passed = out["passed_test"]
    out["t_bin_s"] = np.full(B, np.nan)
    if scenario == QBER and p.engine == MONTE_CARLO:
        with np.errstate(invalid="ignore"):
            passed = np.isfinite(out["qber"]) & (out["qber"] < p.qber_max) \
                & (out["n_key"] >= p.qber_min_key_coincidences)
    if is_qcs(scenario):
        first = Ends(c_rng[:, :1], c_zen[:, :1])
        tb = qcs_precision_s(scenario_budget(SINGLE_UPLINK, p, first, None), rr0[:, None], p)[:, 0]
        out["t_bin_s"] = tb
        precise = scenarios.qcs_precision_mask(tb, p.qcs_target_s)
        passed = precise if scenario == QCS_PRECISION else precise & passed
        prob = out["pass_probability"]
        out["pass_probability"] = (precise.astype(float) if scenario == QCS_PRECISION else
                                   np.where(precise | np.isnan(prob), prob, 0.0))
    out["passed"] = passed
    return out

