"""Count level: coincidence tables drawn directly from their law (docs/physics.md §7).

:func:`sample_tables` draws the tables of many links and runs at once (a whole-Earth grid),
with the exact sampler of :mod:`.sampler` and the rates of :mod:`.rates`;
:func:`sample_swap_tables` draws the tables of the swap scenario (§5.4).
"""

from __future__ import annotations

import numpy as np

from .bell import Settings, true_pair_outcome_probabilities
from .checks import check_nonneg
from .rates import SwapBudget, coincidence_rates, swap_pair_law
from .sampler import equal_mean_groups, sample_cells


def _check_n_runs(n_runs):
    if isinstance(n_runs, bool) or int(n_runs) != n_runs or n_runs < 1:
        raise ValueError(f"n_runs must be a positive integer, got {n_runs!r}")
    return int(n_runs)


def _runs_shape(arrays, n_runs, per_run):
    """Broadcast inputs; with ``per_run`` their last axis is the runs axis."""
    b = np.broadcast_shapes(*(np.shape(x) for x in arrays))
    if per_run:
        if len(b) == 0 or b[-1] not in (1, n_runs):
            raise ValueError(
                f"per_run=True: inputs need a trailing runs axis of length 1 or n_runs={n_runs}, "
                f"got broadcast shape {b}")
        return b[:-1] + (n_runs,)
    return b + (n_runs,)


def sample_tables(rng, eta_a, eta_b, noise_a_hz, noise_b_hz, t_acq_s, n_runs,
                  settings=None, source_rate_hz=1e7, coincidence_window_s=1e-9,
                  accidental_model="physical", visibility=1.0, rotation_rad=0.0, jitter_a_s=0.0,
                  jitter_b_s=0.0, per_run=False, pairs=False):
    """Draw ``n_runs`` coincidence tables per link: int64 (..., n_runs, nA, nB, 2, 2).

    ``eta_a``, ``eta_b``, ``noise_a_hz``, ``noise_b_hz``, ``t_acq_s``,
    ``visibility``, ``rotation_rad`` broadcast to a batch shape ``(...)``
    (e.g. a whole grid), and every run of every link is drawn at once.
    Geometry moving between runs: pass ``per_run=True`` and give the inputs
    a trailing runs axis (length ``n_runs``, or 1 for a quantity constant
    over the runs); the batch shape is then the leading axes.
    ``settings`` defaults to :meth:`Settings.chsh`; ``accidental_model`` is
    ``"physical"`` or ``"paper"`` (module docstring).  Every draw comes from
    ``rng`` (a ``numpy.random.Generator``).

    The result is stored cell-major (each cell's counts over all runs and links contiguous, as
    :func:`bell.bell_test` reads them); ``np.ascontiguousarray`` gives a C-ordered copy.

    ``pairs=True`` draws *pair tables* (..., n_runs, nA, nB, 2) instead: per setting pair
    the equal-outcome count (``++`` plus ``--``) and the opposite-outcome count (``+-``
    plus ``-+``).  These are sums of the full table's cells, drawn directly (a sum of
    independent Poisson cells is Poisson), so every statistic of a Bell test (S, QBER,
    coincidences: :func:`bell.bell_test` with ``pairs=True``) has the same law, at half
    the draws.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    n_runs = _check_n_runs(n_runs)
    settings = Settings.chsh() if settings is None else settings
    t_acq = check_nonneg("t_acq_s", t_acq_s)
    v = check_nonneg("visibility", visibility)
    if (v > 1).any():
        raise ValueError("visibility must be in [0, 1]")
    rot = np.asarray(rotation_rad, dtype=float)
    if np.isnan(rot).any():
        raise ValueError("rotation_rad contains NaN")
    rates = coincidence_rates(eta_a, eta_b, noise_a_hz, noise_b_hz, source_rate_hz,
                              coincidence_window_s, accidental_model, jitter_a_s, jitter_b_s)
    shape = _runs_shape((rates.true_hz, rates.accidental_hz, t_acq, v, rot), n_runs, per_run)
    if not per_run:
        expand = lambda x: np.asarray(x)[..., None]
        t_true, t_acc = expand(rates.true_hz * t_acq), expand(rates.accidental_hz * t_acq)
        v, rot = expand(v), expand(rot)
    else:
        t_true, t_acc = rates.true_hz * t_acq, rates.accidental_hz * t_acq
    cells = (settings.n_a, settings.n_b, 2) if pairs else (settings.n_a, settings.n_b, 2, 2)
    groups = equal_mean_groups(settings, rot if rot.size != 1 else float(rot.reshape(-1)[0]),
                               pairs)
    means = []
    for cells_g, w, ee in groups:
        lam = w * (t_true * (1.0 + v * ee) + t_acc)
        means.append(np.broadcast_to(lam, shape).reshape(-1, n_runs))
    out = sample_cells(rng, means, [g for g, _, _ in groups], int(np.prod(cells)))
    return out.reshape(shape + cells)


def sample_budget_tables(rng, budget, t_acq_s, n_runs, settings=None, source_rate_hz=1e7,
                         coincidence_window_s=1e-9, accidental_model="physical", per_run=False,
                         **kw):
    """:func:`sample_tables` for a :class:`LinkBudget` (or :func:`sample_swap_tables` for a
    :class:`SwapBudget`)."""
    if isinstance(budget, SwapBudget):
        return sample_swap_tables(rng, budget, t_acq_s, n_runs, settings, source_rate_hz,
                                  coincidence_window_s, accidental_model, per_run=per_run)
    return sample_tables(rng, budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
                         t_acq_s, n_runs, settings, source_rate_hz, coincidence_window_s,
                         accidental_model, visibility=budget.visibility, per_run=per_run, **kw)



def sample_swap_tables(rng, budget, t_acq_s, n_runs, settings=None, source_rate_hz=1e7,
                       coincidence_window_s=1e-9, accidental_model="physical", per_run=False):
    """Tables of the swap scenario (docs/physics.md §5.4), int64 (..., n_runs, nA, nB, 2, 2).

    Both downlinks must deliver within one run (``t_acq_s`` = memory
    coherence time): per run ``N_a ~ Poisson(mu_a)``, ``N_b ~
    Poisson(mu_b)`` heralded pairs (:func:`swap_pair_law`) and
    ``min(N_a, N_b)`` swaps.  A swap succeeds with probability ``swap_probability``;
    a failed swap delivers an uncorrelated pair, so the swapped pairs have
    visibility ``swap_probability V_a V_b`` and S scales with ``swap_probability``.  The
    ``min(N_a, N_b)`` pairs are split multinomially over settings and
    outcomes (ground settings picked per detection).  ``per_run`` as in
    :func:`sample_tables`.
    """
    n_runs = _check_n_runs(n_runs)
    settings = Settings.chsh() if settings is None else settings
    mu_a, mu_b, v = swap_pair_law(budget, t_acq_s, source_rate_hz, coincidence_window_s,
                                  accidental_model)
    shape = _runs_shape((mu_a, mu_b, v), n_runs, per_run)
    if not per_run:
        mu_a, mu_b, v = (np.asarray(x)[..., None] for x in (mu_a, mu_b, v))
    mu_a, mu_b, v = (np.broadcast_to(x, shape) for x in (mu_a, mu_b, v))
    n = np.minimum(rng.poisson(mu_a), rng.poisson(mu_b))
    p = true_pair_outcome_probabilities(settings, v)
    p = p * (np.asarray(settings.probs_a)[:, None]
             * np.asarray(settings.probs_b)[None, :])[..., None, None]
    flat = p.reshape(shape + (-1,))
    flat = flat / flat.sum(axis=-1, keepdims=True)
    tab = rng.multinomial(n, flat)
    return tab.reshape(shape + (settings.n_a, settings.n_b, 2, 2)).astype(np.int64)

