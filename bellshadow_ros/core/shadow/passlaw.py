"""The law of a CHSH verdict from its parameters, without drawing tables (docs/physics.md §4).

A Bell test of ``n_runs`` runs passes when no run is undefined and
``S_mean - n_sigma * s_sigma >= 2`` (:func:`..physics.bell.verdict`). At count level every cell
of a run's table is an independent Poisson count, so each of the four CHSH terms of a run,
``E = (X - Y) / (X + Y)`` (signed so that a good source makes it positive), depends on two
numbers only: ``lam``, the expected coincidences of its setting pair per run, and ``c``, the
expected correlator, ``X ~ Poisson(lam (1 + c) / 2)``, ``Y ~ Poisson(lam (1 - c) / 2)``.
With the four terms alike (uniform setting choice, ideal CHSH angles, no frame rotation, as
in the shadows), a cell's verdict law depends on ``(lam, c, n_runs, n_sigma)`` alone.

Exact here: a term is defined with probability ``1 - exp(-lam)``; given that, ``E[E] = c`` and
``Var E = (1 - c^2) E[1/N | N >= 1]`` with ``N ~ Poisson(lam)``; so a defined run's
``S`` has mean ``4 c`` and variance ``4 (1 - c^2) E[1/N | N >= 1]``.

Approximate: :func:`pass_probability_normal` takes a defined run's ``S`` as normal, so that
``(S_mean - 2) / (s_sigma / sqrt(n_runs))`` is a noncentral t; how close that is to the Monte
Carlo (:func:`pass_probability_monte_carlo`, the law of the count sampler itself) is measured
by ``bench/bench_passlaw.py`` and asserted in ``test/test_passlaw.py``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import special, stats

#: Euler-Mascheroni constant.
_EULER_GAMMA = 0.5772156649015329


def mean_inverse_count(lam):
    """``E[1/N | N >= 1]`` for ``N ~ Poisson(lam)``, ``lam > 0`` (array): exactly
    ``(Ei(lam) - ln lam - gamma) / (exp(lam) - 1)``; below ``lam = 1e-3`` the sum over N
    itself (10 terms), above 700 the asymptotic series ``sum_k k! / lam^(k+1)`` (4 terms)."""
    lam = np.asarray(lam, dtype=float)
    if np.any(~np.isfinite(lam)) or np.any(lam <= 0):
        raise ValueError("lam must be finite and > 0")
    small = lam < 1e-3
    with np.errstate(over="ignore", invalid="ignore"):
        big = lam > 700.0        # exp overflows: E[1/N] = 1/lam (1 + 1/lam + 2/lam^2 + ...)
        exact = (special.expi(lam) - np.log(lam) - _EULER_GAMMA) / np.expm1(lam)
    k = np.arange(1, 11)
    lk = np.minimum(lam, 1e-3)[..., None]
    series = (np.exp(-lk[..., 0]) * (lk ** (k - 1) / (k * special.factorial(k))).sum(axis=-1)
              / (-np.expm1(-lk[..., 0]) / lk[..., 0]))
    asym = (1.0 + 1.0 / lam + 2.0 / lam ** 2 + 6.0 / lam ** 3) / lam
    return np.where(small, series, np.where(big, asym, exact))


def run_moments(lam, c):
    """``(p_defined, mean, sigma)`` of one run's S: the probability that all four terms are
    defined, and the exact mean and standard deviation of S given that (arrays)."""
    lam = np.asarray(lam, dtype=float)
    c = np.asarray(c, dtype=float)
    if np.any(np.abs(c) > 1) or np.any(~np.isfinite(c)):
        raise ValueError("c must be in [-1, 1]")
    p_defined = (-np.expm1(-lam)) ** 4
    var = 4.0 * (1.0 - c ** 2) * mean_inverse_count(lam)
    return p_defined, 4.0 * c, np.sqrt(var)


def pass_probability_normal(lam, c, n_runs: int, n_sigma: float):
    """P(pass) of a test of ``n_runs`` runs, each run's S taken as normal with its exact
    moments (:func:`run_moments`): ``p_defined^n_runs`` times the noncentral-t tail
    ``P(T >= n_sigma sqrt(n_runs))``, ``T = (S_mean - 2) / (s_sigma / sqrt(n_runs))`` with
    ``n_runs - 1`` degrees of freedom and noncentrality ``(4 c - 2) sqrt(n_runs) / sigma``
    (interpolated in a table of :func:`noncentral_tail`). Arrays broadcast; values in [0, 1].

    Against the count sampler's own law (:func:`pass_probability_monte_carlo`) the error is
    about ``0.2 / sqrt(lam)`` (``bench/bench_passlaw.py``): 0.006 at ``lam = 1000``
    coincidences per setting pair and run, 0.03 at 30, 0.08 at 5.
    """
    n = _check(n_runs, n_sigma)
    p_def, mu, sigma = run_moments(lam, c)
    with np.errstate(divide="ignore", invalid="ignore"):
        nc = (mu - 2.0) * np.sqrt(n) / sigma
    nc = np.where(sigma > 0, nc, np.where(mu >= 2.0, np.inf, -np.inf))
    grid, tail = noncentral_tail(n, float(n_sigma))
    t = np.interp(nc, grid, tail, left=0.0, right=1.0)
    return np.clip(p_def ** n * t, 0.0, 1.0)


#: Step of the noncentrality grid of :func:`noncentral_tail` (its linear interpolation errs by
#: less than 1e-5 there).
NC_STEP = 0.01


@lru_cache(maxsize=32)
def noncentral_tail(n_runs: int, n_sigma: float):
    """``(nc, P(T >= n_sigma sqrt(n_runs)))`` on a grid of noncentralities (step
    :data:`NC_STEP`, from where the tail is below 1e-12 to where it is above 1 - 1e-12), for
    ``T`` noncentral t with ``n_runs - 1`` degrees of freedom; read-only arrays."""
    q = n_sigma * np.sqrt(n_runs)
    lo, hi = q - 12.0, q + 12.0 + 4.0 * n_sigma
    grid = np.arange(lo, hi + NC_STEP / 2, NC_STEP)
    tail = stats.nct.sf(q, n_runs - 1, grid)
    tail = np.maximum.accumulate(np.clip(tail, 0.0, 1.0))    # monotone in nc, as it is
    for a in (grid, tail):
        a.flags.writeable = False
    return grid, tail


def pass_probability_monte_carlo(rng, lam, c, n_runs: int, n_sigma: float, n_tests: int):
    """P(pass) estimated from ``n_tests`` tests drawn at count level: per run and term
    ``X ~ Poisson(lam (1 + c) / 2)``, ``Y ~ Poisson(lam (1 - c) / 2)``, tested with
    :func:`..physics.bell.bell_test` (the shadows' verdict); scalar ``lam`` and ``c``. Returns
    ``(p, standard error)``."""
    from ..physics.bell import Settings, bell_test
    n = _check(n_runs, n_sigma)
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    settings = Settings.chsh()
    # pair tables (n_tests, n_runs, 2, 2, 2): favourable outcome first for the terms with +1
    # sign in S = -(E11 + E12 - E21 + E22)
    plus = rng.poisson(lam * (1.0 + c) / 2.0, size=(n_tests, n, 2, 2))
    minus = rng.poisson(lam * (1.0 - c) / 2.0, size=(n_tests, n, 2, 2))
    sign = np.array([[-1, -1], [1, -1]])            # the sign each pair's E has in S
    eq = np.where(sign > 0, plus, minus)
    opp = np.where(sign > 0, minus, plus)
    res = bell_test(np.stack((eq, opp), axis=-1), settings, n_sigma, pairs=True)
    p = float(res.passed.mean())
    return p, float(np.sqrt(max(p * (1.0 - p), 1.0 / n_tests) / n_tests))


def _check(n_runs, n_sigma) -> int:
    if isinstance(n_runs, bool) or int(n_runs) != n_runs or n_runs < 2:
        raise ValueError(f"n_runs must be an integer >= 2, got {n_runs!r}")
    if not (np.isfinite(n_sigma) and n_sigma >= 0):
        raise ValueError("n_sigma must be a finite number >= 0")
    return int(n_runs)
