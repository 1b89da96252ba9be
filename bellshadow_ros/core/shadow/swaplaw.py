"""The law of a swap cell's CHSH verdict, without drawing its tables (docs/physics.md §4.1, §5.4).

A swap run holds ``n = min(N_a, N_b)`` swapped pairs, ``N_x ~ Poisson(mu_x)`` the heralded
pairs of each downlink, split multinomially over the setting pairs and outcomes
(:func:`..physics.tables.sample_swap_tables`). With uniform settings and the ideal angles
every CHSH setting pair gets ``Multinomial(n, 1/4)`` of them, and each pair's favourable
outcomes are ``Binomial(n_ij, (1 + c) / 2)``, ``c = v e`` (``v`` the swapped visibility).
A verdict's law therefore depends on ``(mu_lo, rho = mu_lo / mu_hi, c, n_runs, n_sigma)``.

Exact here: the law of ``n`` (:func:`swap_count_pmf`) and the chance that a run has every
CHSH setting pair (:func:`swap_run_defined_probability`, inclusion-exclusion over the four
pairs). :class:`SwapPassTable` tabulates ``P(pass | every run defined)`` by Monte Carlo over
``(ln mu_lo, rho, noncentrality)``; above ``mu_lo`` = :data:`MU_NORMAL` the noncentral-t
regime of :mod:`.passlaw` takes over with the pair count's mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from .passlaw import (
    _check,
    correlator_of,
    mean_inverse_count_fast,
    noncentral_tail,
    provide_table,
)

#: Swapped pairs per run (smaller downlink mean) from which the normal regime is used.
MU_NORMAL = 4000.0
#: ``rho = mu_lo / mu_hi`` grid of the table (0: the larger downlink never limits).
RHO_GRID = (0.0, 0.25, 0.5, 0.75, 1.0)


def swap_count_pmf(mu_lo, rho, n_max: int):
    """``P(min(N_a, N_b) = n)`` for ``n = 0 .. n_max`` (last axis), ``N_a ~ Poisson(mu_lo)``,
    ``N_b ~ Poisson(mu_lo / rho)`` (``rho`` 0: ``N_b`` unbounded)."""
    mu_lo = np.asarray(mu_lo, float)[..., None]
    rho = np.asarray(rho, float)[..., None]
    n = np.arange(n_max + 2)
    sa = stats.poisson.sf(n - 1, mu_lo)                    # P(N_a >= n)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu_hi = np.where(rho > 0, mu_lo / np.where(rho > 0, rho, 1.0), np.inf)
    sb = np.where(np.isfinite(mu_hi), stats.poisson.sf(n - 1, np.where(np.isfinite(mu_hi),
                                                                         mu_hi, 1.0)), 1.0)
    both = sa * sb                                         # P(min >= n)
    return both[..., :-1] - both[..., 1:]


def _all_pairs_filled(n):
    """P(every one of four equally likely setting pairs gets >= 1 of ``n`` pairs)."""
    n = np.asarray(n, float)
    return 1.0 - 4.0 * 0.75 ** n + 6.0 * 0.5 ** n - 4.0 * 0.25 ** n + (n == 0)


def _n_max(mu_lo):
    return int(np.ceil(np.max(mu_lo) + 12.0 * np.sqrt(np.max(mu_lo)) + 20.0))


#: Terms of the defined-run sum (:func:`swap_run_defined_probability`): its increments fall as
#: 0.75^n, below 1e-19 after this many.
_DEFINED_TERMS = 160
#: Downlink means above this change no term of that sum (P(N < 160) < 1e-15 there).
_MU_CLAMP = 400.0


def _survival(mu, n_terms):
    """``P(N >= n)`` for ``n = 1 .. n_terms`` (last axis), ``N ~ Poisson(mu)``, ``mu`` clamped
    at :data:`_MU_CLAMP` (by the pmf recursion)."""
    mu = np.minimum(np.asarray(mu, float), _MU_CLAMP)[..., None]
    k = np.arange(n_terms)
    with np.errstate(under="ignore"):
        log_pmf = -mu + k * np.log(np.maximum(mu, 1e-300)) - np.cumsum(
            np.log(np.maximum(k, 1)))
        cdf = np.cumsum(np.exp(log_pmf), axis=-1)            # P(N <= n - 1), n = 1 ..
    return np.clip(1.0 - cdf, 0.0, 1.0)


def swap_run_defined_probability(mu_a, mu_b):
    """P(a swap run has a coincidence in each CHSH setting pair), exactly (arrays broadcast):
    ``sum_n P(min(N_a, N_b) >= n) (F(n) - F(n - 1))``, ``F(n)`` the chance that ``n`` pairs
    fill all four setting pairs (its increments fall as 0.75^n: 160 terms)."""
    mu_a, mu_b = np.broadcast_arrays(np.asarray(mu_a, float), np.asarray(mu_b, float))
    n = np.arange(1, _DEFINED_TERMS + 1)
    d_f = _all_pairs_filled(n) - _all_pairs_filled(n - 1)
    both = _survival(mu_a, _DEFINED_TERMS) * _survival(mu_b, _DEFINED_TERMS)
    return np.clip(both @ d_f, 0.0, 1.0)


def swap_pair_coordinate(mu_lo, rho):
    """The table's count coordinate: ``E[min(N_a, N_b)] / 4`` with both counts taken as normal
    (``mu_lo - s (phi(z) - z Q(z))``, ``s^2 = mu_lo + mu_hi``, ``z = (mu_hi - mu_lo) / s``), at
    least 1e-3; a smooth stand-in for the mean pairs per setting pair, the same in the table's
    build and its lookup."""
    mu_lo = np.asarray(mu_lo, float)
    rho = np.asarray(rho, float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        mu_hi = np.where(rho > 0, mu_lo / np.where(rho > 0, rho, 1.0), np.inf)
        s = np.sqrt(mu_lo + mu_hi)
        z = np.where(np.isfinite(s) & (s > 0), (mu_hi - mu_lo) / s, np.inf)
        gap = np.where(np.isfinite(z), s * (stats.norm.pdf(z) - z * stats.norm.sf(z)), 0.0)
    return np.maximum(mu_lo - gap, 4e-3) / 4.0


def _nc_of(lam_pair, c, n_runs):
    """The noncentrality coordinate of the table: :mod:`.passlaw`'s, with the mean pairs per
    setting pair ``lam_pair`` (a smooth, monotone map of ``c``; exact only in the normal
    regime)."""
    var = 4.0 * (1.0 - np.asarray(c, float) ** 2) * mean_inverse_count_fast(lam_pair)
    with np.errstate(divide="ignore", invalid="ignore"):
        nc = (4.0 * np.asarray(c, float) - 2.0) * np.sqrt(n_runs) / np.sqrt(var)
    return np.where(var > 0, nc, np.where(np.asarray(c) >= 0.5, np.inf, -np.inf))


@dataclass(frozen=True)
class SwapPassTable:
    """``P(pass | every run defined)`` of a swap cell on a grid of ``ln mu_lo``, ``rho`` and
    noncentrality, each entry from ``n_tests`` Monte Carlo tests of the shadows' verdict
    (:func:`..physics.bell.bell_test`) on pair tables drawn given that every run is defined."""

    n_runs: int
    n_sigma: float
    n_tests: int
    log_mu: np.ndarray
    rho: np.ndarray
    nc: np.ndarray
    p: np.ndarray

    @classmethod
    def build(cls, rng, n_runs: int, n_sigma: float, n_tests: int = 3000, mu_min: float = 4.0,
              n_mu: int = 20, nc_step: float = 0.5, progress=None) -> "SwapPassTable":
        n = _check(n_runs, n_sigma)
        q = n_sigma * np.sqrt(n)
        log_mu = np.linspace(np.log(mu_min), np.log(MU_NORMAL), n_mu)
        rho = np.array(RHO_GRID)
        nc = np.arange(q - 8.0, q + 10.0 + nc_step / 2, nc_step)
        p = np.empty((n_mu, rho.size, nc.size))
        for i, lm in enumerate(log_mu):
            mu = float(np.exp(lm))
            for j, r in enumerate(rho):
                lam_pair = float(swap_pair_coordinate(mu, r))
                for k, c in enumerate(correlator_of(lam_pair, nc, n)):
                    p[i, j, k] = _defined_swap_pass_frequency(rng, mu, float(r), float(c), n,
                                                              n_sigma, n_tests)
                p[i, j] = np.maximum.accumulate(p[i, j])     # monotone in nc, as the law is
            if progress is not None:
                progress(i + 1, n_mu)
        for a in (log_mu, rho, nc, p):
            a.flags.writeable = False
        return cls(n, float(n_sigma), int(n_tests), log_mu, rho, nc, p)

    def save(self, path) -> None:
        np.savez_compressed(path, n_runs=self.n_runs, n_sigma=self.n_sigma, n_tests=self.n_tests,
                            log_mu=self.log_mu, rho=self.rho, nc=self.nc, p=self.p)

    @classmethod
    def load(cls, path) -> "SwapPassTable":
        """A table written by :meth:`save`; ``ValueError`` naming ``path`` when it is not one."""
        try:
            with np.load(path, allow_pickle=False) as z:
                t = cls(int(z["n_runs"]), float(z["n_sigma"]), int(z["n_tests"]),
                        *(np.array(z[k], float) for k in ("log_mu", "rho", "nc", "p")))
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(f"{path}: not a swap pass table ({e})") from e
        if t.p.shape != (t.log_mu.size, t.rho.size, t.nc.size) or not np.all(
                (t.p >= 0) & (t.p <= 1)):
            raise ValueError(f"{path}: not a swap pass table (shape or values)")
        return t

    def defined_pass_probability(self, mu_lo, rho, nc):
        """Trilinear interpolation (edges held; 0 left of the nc grid, 1 right of it)."""
        lm = np.clip(np.log(np.asarray(mu_lo, float)), self.log_mu[0], self.log_mu[-1])
        fi = np.interp(lm, self.log_mu, np.arange(self.log_mu.size))
        fj = np.interp(np.clip(rho, 0.0, 1.0), self.rho, np.arange(self.rho.size))
        x = np.asarray(nc, float)
        f = np.clip((x - self.nc[0]) / (self.nc[1] - self.nc[0]), 0.0, self.nc.size - 1.0)
        i0 = np.minimum(fi.astype(int), self.log_mu.size - 2)
        j0 = np.minimum(fj.astype(int), self.rho.size - 2)
        k0 = np.minimum(f.astype(int), self.nc.size - 2)
        wi, wj, wk = fi - i0, fj - j0, f - k0
        out = 0.0
        for di, a in ((0, 1 - wi), (1, wi)):
            for dj, b in ((0, 1 - wj), (1, wj)):
                for dk, cc in ((0, 1 - wk), (1, wk)):
                    out = out + a * b * cc * self.p[i0 + di, j0 + dj, k0 + dk]
        return np.where(x < self.nc[0], 0.0, np.where(x > self.nc[-1], 1.0, out))


def _defined_swap_pass_frequency(rng, mu_lo, rho, c, n_runs, n_sigma, n_tests):
    """Pass frequency of ``n_tests`` swap tests given that every run is defined: ``n`` drawn
    from its law given a defined run, split ``Multinomial(n, 1/4)`` over the setting pairs
    (redrawn while a pair is empty), favourable outcomes ``Binomial(n_ij, (1 + c) / 2)``."""
    from ..physics.bell import Settings, bell_test
    n_max = _n_max(mu_lo)
    w = swap_count_pmf(mu_lo, rho, n_max) * _all_pairs_filled(np.arange(n_max + 1))
    w = np.clip(w, 0.0, None)
    w /= w.sum()
    shape = (n_tests, n_runs)
    n = rng.choice(n_max + 1, size=shape, p=w)
    split = rng.multinomial(n, [0.25] * 4)                  # (n_tests, n_runs, 4)
    empty = (split == 0).any(axis=-1)
    while empty.any():
        split[empty] = rng.multinomial(n[empty], [0.25] * 4)
        empty = (split == 0).any(axis=-1)
    cnt = split.reshape(shape + (2, 2))
    x = rng.binomial(cnt, (1.0 + c) / 2.0)
    sign = np.array([[-1, -1], [1, -1]])
    eq = np.where(sign > 0, x, cnt - x)
    res = bell_test(np.stack((eq, cnt - eq), axis=-1), Settings.chsh(), n_sigma, pairs=True)
    return float(res.passed.mean())


def swap_pass_probability(mu_a, mu_b, c, table: SwapPassTable):
    """P(pass) of swap cells with per-run heralded-pair means ``mu_a``, ``mu_b`` and term
    correlator ``c`` (arrays broadcast): ``P(defined run)^n_runs``
    (:func:`swap_run_defined_probability`) times the table below :data:`MU_NORMAL`, the
    noncentral-t regime (:mod:`.passlaw`) above it."""
    mu_a, mu_b, c = np.broadcast_arrays(*(np.asarray(x, float) for x in (mu_a, mu_b, c)))
    mu_lo, mu_hi = np.minimum(mu_a, mu_b), np.maximum(mu_a, mu_b)
    out = np.zeros(mu_lo.shape)
    some = mu_lo > 0
    if not some.any():
        return out
    lo, hi, cc = mu_lo[some], mu_hi[some], c[some]
    rho = lo / hi
    n = table.n_runs
    p_def = swap_run_defined_probability(lo, hi)
    nc = _nc_of(swap_pair_coordinate(lo, rho), cc, n)
    grid, tail = noncentral_tail(n, table.n_sigma)
    normal = np.interp(nc, grid, tail, left=0.0, right=1.0)
    tab = table.defined_pass_probability(lo, rho, np.clip(nc, -1e6, 1e6))
    out[some] = np.clip(p_def ** n * np.where(lo < MU_NORMAL, tab, normal), 0.0, 1.0)
    return out


#: Tests per entry of the shipped swap table and of one built on demand.
SWAP_N_TESTS = 3000


def swap_table_file_name(n_runs: int, n_sigma: float) -> str:
    return f"swap_n{int(n_runs)}_sigma{float(n_sigma):g}.npz"


def swap_table_seed(n_runs: int, n_sigma: float) -> np.random.Generator:
    """The generator a swap table of ``(n_runs, n_sigma)`` is built from."""
    return np.random.default_rng(np.random.SeedSequence(
        [0x5A4B, int(n_runs), int(round(float(n_sigma) * 1e6))]))


#: CPU seconds per run of the test to build a swap table (one core; the log's estimate).
SWAP_BUILD_S_PER_RUN = 12.0


def swap_table_for(n_runs: int, n_sigma: float) -> SwapPassTable:
    """The swap table of ``(n_runs, n_sigma)`` (:func:`.passlaw.provide_table`): shipped for
    30 runs at 1 sigma, else cached, else built now (about :data:`SWAP_BUILD_S_PER_RUN` s per
    run of the test), with its progress logged."""
    n = _check(n_runs, n_sigma)
    key = (n, float(n_sigma))
    return provide_table("swap pass table", SwapPassTable, swap_table_file_name(*key), key,
                         lambda progress: SwapPassTable.build(swap_table_seed(*key), n, key[1],
                                                              n_tests=SWAP_N_TESTS,
                                                              progress=progress),
                         seconds=SWAP_BUILD_S_PER_RUN * n)
