"""A cell's CHSH pass probability from its link budget, without drawing its tables.

:func:`chsh_term_parameters` turns a :class:`~..physics.rates.LinkBudget` into the two numbers
that fix a verdict's law (:mod:`.passlaw`): ``lam``, the expected coincidences of each CHSH
setting pair per run, and ``c``, each term's expected correlator. The rates are those the
count sampler draws from (:func:`~..physics.rates.coincidence_rates`; per setting pair
``p_a p_b (T + A) t_acq`` coincidences, correlator ``V e T / (T + A)``), so the law is the
Monte Carlo engine's. :func:`chsh_pass_probability` averages each over the test's runs (the
geometry moves little in ``n_runs t_acq``) and reads :func:`.passlaw.pass_probability`.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from ..physics.bell import Settings
from ..physics.rates import LinkBudget, SwapBudget, coincidence_rates, swap_pair_law
from ..physics.scenarios import QBER
from .params import ShadowParams
from .passlaw import PassTable, pass_probability, table_for
from .swaplaw import swap_pair_coordinate, swap_pass_probability, swap_table_for
from .terms import chsh_terms, pair_terms


def _rates(budget, p: ShadowParams, what: str):
    """The count sampler's true and accidental rates of a single link's budget (a swap's
    tables are not Poisson per cell: refused, naming ``what``)."""
    if isinstance(budget, SwapBudget):
        raise ValueError(f"a swap's tables are not Poisson per cell: its {what} is not "
                         "computed here")
    return coincidence_rates(budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
                             p.hardware.source_rate_hz, p.coincidence_window_s,
                             p.accidental_model)


def chsh_term_parameters(budget: LinkBudget, settings, p: ShadowParams, rates=None):
    """``(lam, c)`` of each CHSH term for a single link's budget (arrays of its shape);
    ``rates``: its :func:`~..physics.rates.coincidence_rates`, if already computed."""
    r = _rates(budget, p, "pass probability") if rates is None else rates
    w, e = chsh_terms(settings)
    total = np.asarray(r.true_hz + r.accidental_hz, float)
    lam = w * total * p.t_acq_s
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(total > 0, np.asarray(budget.visibility) * e * r.true_hz
                     / np.where(total > 0, total, 1.0), 0.0)
    return lam, c


def chsh_pass_probability(budget: LinkBudget, settings, p: ShadowParams, table: PassTable,
                          rates=None):
    """P(pass) of each link of a per-run budget (arrays (..., n_runs)): ``lam`` and ``c``
    averaged over the runs, then :func:`.passlaw.pass_probability`."""
    if (table.n_runs, table.n_sigma) != (int(p.n_runs), float(p.n_sigma)):
        raise ValueError(f"the table is for n_runs {table.n_runs}, n_sigma {table.n_sigma:g}; "
                         f"the shadow asks {p.n_runs}, {p.n_sigma:g}")
    lam, c = chsh_term_parameters(budget, settings, p, rates)
    lam = np.asarray(lam, float)
    c = np.broadcast_to(c, lam.shape)
    out = np.zeros(lam.shape[:-1])
    some = lam.mean(axis=-1) > 0
    out[some] = pass_probability(lam.mean(axis=-1)[some], c.mean(axis=-1)[some], table)
    return out


def qber_terms(settings) -> tuple[np.ndarray, np.ndarray]:
    """``(w, e)`` of each key-basis setting pair: its share of the coincidences (``p_a p_b``)
    and its unit-visibility correlator (-1: equal angles, opposite outcomes)."""
    if not settings.key_pairs:
        raise ValueError("the settings have no key-basis pair: no QBER")
    return pair_terms(settings, settings.key_pairs)


def qber_pass_probability(budget: LinkBudget, settings, p: ShadowParams):
    """P(QBER verdict) of each link of a per-run budget (arrays (..., k): ``n_runs`` runs, or
    any ``k`` samples of them, e.g. the first and last run: their mean stands for a run),
    exactly.

    The verdict pools the key-basis coincidences of all runs: ``n_key >= max(1,
    qber_min_key_coincidences)`` and ``n_err / n_key < qber_max``. Every key cell is Poisson,
    so ``n_key ~ Poisson(L)`` and, given ``n_key``, ``n_err ~ Binomial(n_key, q)`` with ``L``
    the summed means and ``q`` their error share (``(1 + V e T / (T + A)) / 2`` per cell);
    the sum over ``n_key`` is taken over ``L +- 12 sqrt(L)``.
    """
    r = _rates(budget, p, "QBER law")
    w, e = qber_terms(settings)
    total = np.asarray(r.true_hz + r.accidental_hz, float) * p.t_acq_s
    v_true = np.asarray(budget.visibility) * np.asarray(r.true_hz, float) * p.t_acq_s
    # the test's n_runs runs from the budget's (..., k) samples of them (k = n_runs: every run)
    n = int(p.n_runs)
    lam_key = (w.sum() * total).mean(axis=-1) * n                      # (...,)
    lam_err = (0.5 * (w.sum() * total + (w * e).sum() * v_true)).mean(axis=-1) * n
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.where(lam_key > 0, lam_err / np.where(lam_key > 0, lam_key, 1.0), 0.0)
    m0 = max(1, int(p.qber_min_key_coincidences))
    out = np.zeros(lam_key.shape)
    flat_l, flat_q, flat_o = lam_key.reshape(-1), q.reshape(-1), out.reshape(-1)
    width = np.ceil(12.0 * np.sqrt(flat_l) + 12.0)
    # cells of similar count ranges together: one (cells, m) array per group
    group = np.ceil(np.log2(width)).astype(int)
    for g in np.unique(group):
        idx = np.flatnonzero(group == g)
        span = int(2 ** g) * 2 + 1
        lo = np.maximum(m0, np.floor(flat_l[idx] - 2 ** g)).astype(np.int64)
        m = lo[:, None] + np.arange(span)[None, :]
        k = _errors_allowed(m, p.qber_max)
        prob = stats.poisson.pmf(m, flat_l[idx, None]) * \
            stats.binom.cdf(k, m, flat_q[idx, None])
        flat_o[idx] = prob.sum(axis=1)
    return np.clip(out, 0.0, 1.0)


def _errors_allowed(m, qber_max):
    """The largest error count ``k`` with ``k / m < qber_max`` in floating point, as the
    verdict compares them (-1 where none is)."""
    m = np.asarray(m)
    k = np.floor(qber_max * m).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(k / np.maximum(m, 1) < qber_max, k, k - 1)
        k = np.where((k + 1) / np.maximum(m, 1) < qber_max, k + 1, k)
    return k


def tabulated_cells(scenario: str, p: ShadowParams, budget, n_sigma: float, rates=None):
    """``(pass_probability, coincidences_per_run)`` of cells from their budget at some of the
    runs (arrays (B, k), e.g. the first and last, or the middle): the QBER verdict's exact law
    (:func:`qber_pass_probability`) for ``qber``, a swap's from its own table
    (:func:`swap_cells`), else the CHSH verdict's from the pass table of ``(n_runs,
    n_sigma)`` (:func:`.passlaw.table_for`); the expected coincidences per run over all
    settings, averaged over the runs. ``rates``: the budget's coincidence rates, if already
    computed (single links)."""
    if isinstance(budget, SwapBudget):
        return swap_cells(budget, p, n_sigma)
    r = _rates(budget, p, "coincidences") if rates is None else rates
    if scenario == QBER:
        prob = qber_pass_probability(budget, Settings.qkd(), p)
    else:
        prob = chsh_pass_probability(budget, p.bell_settings, p.with_(n_sigma=n_sigma),
                                     table_for(int(p.n_runs), float(n_sigma)), r)
    coinc = (np.asarray(r.true_hz + r.accidental_hz, float) * p.t_acq_s).mean(axis=-1)
    return prob, coinc


def swap_cells(budget: SwapBudget, p: ShadowParams, n_sigma: float):
    """``(pass_probability, swapped_pairs_per_run)`` of swap cells (arrays (B, k)): the
    heralded-pair means of both downlinks and the swapped visibility
    (:func:`~..physics.rates.swap_pair_law`, averaged over the runs given), read in the swap
    table of ``(n_runs, n_sigma)`` (:func:`.swaplaw.swap_pass_probability`); the swapped
    pairs per run ``E[min(N_a, N_b)]`` in the normal approximation
    (:func:`.swaplaw.swap_pair_coordinate`)."""
    mu_a, mu_b, v = np.broadcast_arrays(*(np.asarray(x, float) for x in swap_pair_law(
        budget, p.t_acq_s, p.hardware.source_rate_hz, p.coincidence_window_s,
        p.accidental_model)))
    _, e = chsh_terms(p.bell_settings)
    mu_a, mu_b = mu_a.mean(axis=-1), mu_b.mean(axis=-1)
    c = np.clip(v.mean(axis=-1) * e, -1.0, 1.0)
    prob = swap_pass_probability(mu_a, mu_b, c, swap_table_for(int(p.n_runs), float(n_sigma)))
    lo, hi = np.minimum(mu_a, mu_b), np.maximum(mu_a, mu_b)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(hi > 0, lo / np.where(hi > 0, hi, 1.0), 0.0)
    return prob, np.where(lo > 0, 4.0 * swap_pair_coordinate(lo, rho), 0.0)


def asymptotic_cells(scenario: str, p: ShadowParams, budget, n_sigma: float) -> dict:
    """The asymptotic verdict of cells (the ``asymptotic`` engine: no finite-statistics law,
    labelled so in every output), from their budget at some of the runs (arrays (B, k)):
    ``S = 4 c`` (``2 sqrt 2 V`` at the ideal angles, ``V`` with the accidentals) and a run's
    ``sigma = 2 sqrt((1 - c^2) / lam)`` from the expected coincidences ``lam`` of a setting
    pair, passing when ``S - n_sigma sigma >= 2``; ``qber``: the expected QBER below
    ``qber_max`` on at least ``qber_min_key_coincidences`` expected key coincidences. Returns
    ``passed``, ``s_mean``, ``s_sigma``, ``qber`` and ``coincidences_per_run`` (B,)."""
    if isinstance(budget, SwapBudget):
        mu_a, mu_b, v = np.broadcast_arrays(*(np.asarray(x, float) for x in swap_pair_law(
            budget, p.t_acq_s, p.hardware.source_rate_hz, p.coincidence_window_s,
            p.accidental_model)))
        _, e = chsh_terms(p.bell_settings)
        lo, hi = np.minimum(mu_a, mu_b).mean(axis=-1), np.maximum(mu_a, mu_b).mean(axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            rho = np.where(hi > 0, lo / np.where(hi > 0, hi, 1.0), 0.0)
        lam = np.where(lo > 0, swap_pair_coordinate(lo, rho), 0.0)
        c = np.clip(v.mean(axis=-1) * e, -1.0, 1.0)
        coinc, q = 4.0 * lam, np.full(lam.shape, np.nan)
    else:
        lam, c = chsh_term_parameters(budget, p.bell_settings, p)
        lam, c = np.asarray(lam, float).mean(axis=-1), np.broadcast_to(c, np.shape(lam)).mean(-1)
        r = _rates(budget, p, "coincidences")
        coinc = (np.asarray(r.true_hz + r.accidental_hz, float) * p.t_acq_s).mean(axis=-1)
        q = np.full(lam.shape, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        sigma = np.where(lam > 0, 2.0 * np.sqrt((1.0 - c ** 2) / np.where(lam > 0, lam, 1.0)),
                         np.nan)
    s = np.where(lam > 0, 4.0 * c, np.nan)
    with np.errstate(invalid="ignore"):
        passed = np.nan_to_num(s - n_sigma * sigma, nan=-np.inf) >= 2.0
    if scenario == QBER:
        r = _rates(budget, p, "QBER")
        w, ek = qber_terms(Settings.qkd())
        total = np.asarray(r.true_hz + r.accidental_hz, float) * p.t_acq_s
        v_true = np.asarray(budget.visibility) * np.asarray(r.true_hz, float) * p.t_acq_s
        lam_key = (w.sum() * total).mean(axis=-1) * int(p.n_runs)
        lam_err = (0.5 * (w.sum() * total + (w * ek).sum() * v_true)).mean(axis=-1) \
            * int(p.n_runs)
        with np.errstate(invalid="ignore", divide="ignore"):
            q = np.where(lam_key > 0, lam_err / np.where(lam_key > 0, lam_key, 1.0), np.nan)
        passed = (np.nan_to_num(q, nan=1.0) < p.qber_max) \
            & (lam_key >= max(1, int(p.qber_min_key_coincidences)))
    return {"passed": passed, "s_mean": s, "s_sigma": sigma, "qber": q,
            "coincidences_per_run": coinc}
