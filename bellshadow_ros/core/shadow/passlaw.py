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
by ``bench/bench_passlaw.py`` and asserted in ``test/test_passlaw.py``. Its error, up to 0.03
at ``lam`` = 5 to 10, is too large at a shadow's edge (a few coincidences per setting pair
and run), so :class:`PassTable` tabulates ``P(pass | every run defined)`` by Monte Carlo below
:data:`LAM_NORMAL`, over ``(ln lam, noncentrality)``, the coordinates in which it is smooth.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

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


@lru_cache(maxsize=1)
def _inverse_count_table():
    """``(ln lam, E[1/N | N >= 1])`` on 8192 points from ``lam`` = 1e-3 to 700 (read-only)."""
    x = np.linspace(np.log(1e-3), np.log(700.0), 8192)
    y = mean_inverse_count(np.exp(x))
    for a in (x, y):
        a.flags.writeable = False
    return x, y


def mean_inverse_count_fast(lam):
    """:func:`mean_inverse_count` interpolated linearly in ``ln lam`` between 1e-3 and 700
    (relative error below 1e-6), exact outside; ``lam > 0`` unchecked."""
    lam = np.asarray(lam, dtype=float)
    x, y = _inverse_count_table()
    inside = (lam >= 1e-3) & (lam <= 700.0)
    if inside.all():
        return np.interp(np.log(lam), x, y)
    out = np.empty(lam.shape)
    out[inside] = np.interp(np.log(lam[inside]), x, y)
    out[~inside] = mean_inverse_count(lam[~inside])
    return out


def run_moments(lam, c, fast: bool = False):
    """``(p_defined, mean, sigma)`` of one run's S: the probability that all four terms are
    defined, and the exact mean and standard deviation of S given that (arrays); ``fast``:
    with :func:`mean_inverse_count_fast`."""
    lam = np.asarray(lam, dtype=float)
    c = np.asarray(c, dtype=float)
    if np.any(np.abs(c) > 1) or np.any(~np.isfinite(c)):
        raise ValueError("c must be in [-1, 1]")
    p_defined = (-np.expm1(-lam)) ** 4
    if fast and np.all(lam > 0):
        var = 4.0 * (1.0 - c ** 2) * mean_inverse_count_fast(lam)
    else:
        var = 4.0 * (1.0 - c ** 2) * mean_inverse_count(lam)
    return p_defined, 4.0 * c, np.sqrt(var)


def pass_probability_normal(lam, c, n_runs: int, n_sigma: float):
    """P(pass) of a test of ``n_runs`` runs, each run's S taken as normal with its exact
    moments (:func:`run_moments`): ``p_defined^n_runs`` times the noncentral-t tail
    ``P(T >= n_sigma sqrt(n_runs))``, ``T = (S_mean - 2) / (s_sigma / sqrt(n_runs))`` with
    ``n_runs - 1`` degrees of freedom and noncentrality ``(4 c - 2) sqrt(n_runs) / sigma``
    (interpolated in a table of :func:`noncentral_tail`). Arrays broadcast; values in [0, 1].

    Against the count sampler's own law (:func:`pass_probability_monte_carlo`) the error is
    (``bench/bench_passlaw.py``, 20000 tests a point, 30 runs, 1 sigma) at most 0.03 at
    ``lam`` = 5 to 10 coincidences per setting pair and run, 0.01 at 30 to 100, 0.005 at 300,
    0.003 at 1000 and above.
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


#: Coincidences per setting pair and run from which :func:`pass_probability` uses the normal
#: regime (error below about 0.007 there); below it, the table of :class:`PassTable`.
LAM_NORMAL = 1000.0


def correlator_of(lam, nc, n_runs: int):
    """The correlator ``c`` at which a run of ``lam`` coincidences per setting pair has
    noncentrality ``nc = (4 c - 2) sqrt(n_runs) / sigma_run`` (the inverse, in closed form, of
    the monotone map of :func:`run_moments`); in [-1, 1)."""
    a = np.asarray(nc, float) * 2.0 * np.sqrt(mean_inverse_count(lam)) / np.sqrt(n_runs)
    c = (8.0 + np.sign(a) * np.abs(a) * np.sqrt(12.0 + a * a)) / (16.0 + a * a)
    return np.clip(c, -1.0, 1.0)


@dataclass(frozen=True)
class PassTable:
    """``P(pass | every run defined)`` on a grid of ``ln lam`` (rows) and noncentrality
    (columns), each entry from ``n_tests`` Monte Carlo tests of the shadows' verdict
    (:func:`..physics.bell.bell_test`) on pair tables drawn given that every term is defined;
    its standard error is at most ``0.5 / sqrt(n_tests)``. Build with :meth:`build`."""

    n_runs: int
    n_sigma: float
    n_tests: int
    log_lam: np.ndarray
    nc: np.ndarray
    p: np.ndarray

    @classmethod
    def build(cls, rng, n_runs: int, n_sigma: float, n_tests: int = 4000,
              lam_min: float = 0.5, lam_max: float = LAM_NORMAL, n_lam: int = 25,
              nc_step: float = 0.25, progress=None) -> "PassTable":
        """Tabulate from ``rng``; ``progress(done, total)`` after each row if given."""
        n = _check(n_runs, n_sigma)
        if not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a numpy.random.Generator")
        q = n_sigma * np.sqrt(n)
        log_lam = np.linspace(np.log(lam_min), np.log(lam_max), n_lam)
        nc = np.arange(q - 8.0, q + 10.0 + nc_step / 2, nc_step)
        p = np.empty((n_lam, nc.size))
        for i, ll in enumerate(log_lam):
            lam = float(np.exp(ll))
            for j, c in enumerate(correlator_of(lam, nc, n)):
                p[i, j] = _defined_pass_frequency(rng, lam, float(c), n, n_sigma, n_tests)
            p[i] = np.maximum.accumulate(p[i])     # monotone in nc, as the law is
            if progress is not None:
                progress(i + 1, n_lam)
        for a in (log_lam, nc, p):
            a.flags.writeable = False
        return cls(n, float(n_sigma), int(n_tests), log_lam, nc, p)

    def save(self, path) -> None:
        """Write the table to ``path`` (``.npz``)."""
        np.savez_compressed(path, n_runs=self.n_runs, n_sigma=self.n_sigma,
                            n_tests=self.n_tests, log_lam=self.log_lam, nc=self.nc, p=self.p)

    @classmethod
    def load(cls, path) -> "PassTable":
        """A table written by :meth:`save`; ``ValueError`` naming ``path`` when it is not one
        (missing arrays, shapes that disagree, probabilities outside [0, 1])."""
        try:
            with np.load(path, allow_pickle=False) as z:
                t = cls(int(z["n_runs"]), float(z["n_sigma"]), int(z["n_tests"]),
                        np.array(z["log_lam"], float), np.array(z["nc"], float),
                        np.array(z["p"], float))
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(f"{path}: not a pass-probability table ({e})") from e
        ok = (t.p.shape == (t.log_lam.size, t.nc.size) and t.log_lam.size >= 2
              and t.nc.size >= 2 and np.all(np.diff(t.log_lam) > 0)
              and np.all(np.diff(t.nc) > 0) and np.all((t.p >= 0) & (t.p <= 1)))
        if not ok:
            raise ValueError(f"{path}: not a pass-probability table (grid or values out of "
                             "shape or range)")
        for a in (t.log_lam, t.nc, t.p):
            a.flags.writeable = False
        return t

    def defined_pass_probability(self, lam, nc):
        """Bilinear interpolation of the table (edges held: below ``lam_min`` the first row,
        0 left of the grid, 1 right of it)."""
        ll = np.clip(np.log(np.asarray(lam, float)), self.log_lam[0], self.log_lam[-1])
        x = np.asarray(nc, float)
        fi = np.interp(ll, self.log_lam, np.arange(self.log_lam.size))
        i0 = np.minimum(fi.astype(int), self.log_lam.size - 2)
        w = fi - i0
        i0, x, w = np.broadcast_arrays(i0, x, w)
        grid = self.nc
        f = np.clip((x - grid[0]) / (grid[1] - grid[0]), 0.0, grid.size - 1.0)
        j0 = np.minimum(f.astype(int), grid.size - 2)
        t = f - j0
        flat = self.p.reshape(-1)            # the four corners by flat index, one take each
        base = i0 * grid.size + j0
        lo = (1.0 - t) * flat.take(base) + t * flat.take(base + 1)
        hi = (1.0 - t) * flat.take(base + grid.size) + t * flat.take(base + grid.size + 1)
        v = (1.0 - w) * lo + w * hi
        return np.where(x < grid[0], 0.0, np.where(x > grid[-1], 1.0, v))


def _defined_pass_frequency(rng, lam, c, n_runs, n_sigma, n_tests):
    """Pass frequency of ``n_tests`` tests given that every term of every run is defined:
    ``N ~ Poisson(lam)`` given ``N >= 1``, the favourable outcomes ``X ~ Binomial(N, (1+c)/2)``
    (the law of two Poisson halves given their sum)."""
    from ..physics.bell import Settings, bell_test
    shape = (n_tests, n_runs, 2, 2)
    n = rng.poisson(lam, size=shape)
    zero = n == 0
    while zero.any():                     # zero-truncated: redraw the empty terms
        n[zero] = rng.poisson(lam, size=int(zero.sum()))
        zero = n == 0
    x = rng.binomial(n, (1.0 + c) / 2.0)
    sign = np.array([[-1, -1], [1, -1]])
    eq = np.where(sign > 0, x, n - x)
    res = bell_test(np.stack((eq, n - eq), axis=-1), Settings.chsh(), n_sigma, pairs=True)
    return float(res.passed.mean())


def pass_probability(lam, c, table: PassTable):
    """P(pass) of cells with ``lam`` coincidences per setting pair and run and correlator
    ``c`` (arrays broadcast), for the table's ``n_runs`` and ``n_sigma``: ``p_defined^n_runs``
    times the table below :data:`LAM_NORMAL`, the normal regime above it."""
    n, k = table.n_runs, table.n_sigma
    lam = np.asarray(lam, float)
    p_def, mu, sigma = run_moments(lam, c, fast=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        nc = (mu - 2.0) * np.sqrt(n) / sigma
    nc = np.where(sigma > 0, nc, np.where(mu >= 2.0, np.inf, -np.inf))
    grid, tail = noncentral_tail(n, k)
    lam, nc = np.broadcast_arrays(lam, nc)
    big = lam >= LAM_NORMAL
    p = np.empty(lam.shape)
    if big.any():                      # each regime only where it applies
        p[big] = np.interp(nc[big], grid, tail, left=0.0, right=1.0)
    small = ~big
    if small.any():
        p[small] = table.defined_pass_probability(lam[small], np.clip(nc[small], -1e6, 1e6))
    return np.clip(np.broadcast_to(p_def, p.shape) ** n * p, 0.0, 1.0)


#: Monte Carlo tests per entry of a table built on demand (:func:`table_for`): its standard
#: error is at most 0.008. The shipped table (``data/``) has :data:`SHIPPED_N_TESTS`.
BUILD_N_TESTS = 4000
SHIPPED_N_TESTS = 8000
_DATA = Path(__file__).resolve().parent / "data"
_TABLES: dict = {}
log = logging.getLogger("bellshadow.passlaw")


def table_file_name(n_runs: int, n_sigma: float) -> str:
    """The file name of the table of ``(n_runs, n_sigma)``, e.g. ``pass_n30_sigma1.npz``."""
    return f"pass_n{int(n_runs)}_sigma{float(n_sigma):g}.npz"


def table_seed(n_runs: int, n_sigma: float) -> np.random.Generator:
    """The generator a table of ``(n_runs, n_sigma)`` is built from: one per pair, so a
    table built anywhere is the same table."""
    return np.random.default_rng(np.random.SeedSequence(
        [0x7AB1E, int(n_runs), int(round(float(n_sigma) * 1e6))]))


def cache_dir() -> Path:
    """Where tables built on demand are kept: ``$BELLSHADOW_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/bellshadow``, else ``~/.cache/bellshadow``."""
    env = os.environ.get("BELLSHADOW_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "bellshadow"


def _progress(what: str, key: tuple, started: float):
    """A ``progress(done, total)`` that logs every tenth of a table's build."""
    state = {"next": 10}

    def progress(done: int, total: int) -> None:
        pct = 100 * done // max(total, 1)
        if pct >= state["next"] or done == total:
            state["next"] = pct // 10 * 10 + 10
            log.warning("%s for n_runs=%d, n_sigma=%g: %d%% (%d of %d rows, %.0f s)", what,
                        key[0], key[1], pct, done, total, time.monotonic() - started)
    return progress


def provide_table(what: str, cls, name: str, key: tuple, build, seconds: float | None = None):
    """A table of ``cls`` for ``key = (n_runs, n_sigma)``: kept in memory, else the package's
    (``data/name``), else the cache's (:func:`cache_dir`), else ``build(progress)`` now,
    logging where it will be cached, how long it takes (``seconds``, an estimate) and its
    progress, then cached (written whole, then renamed); ``what`` names it in the log."""
    if (what, key) in _TABLES:
        return _TABLES[(what, key)]
    for path in (_DATA / name, cache_dir() / name):
        if path.is_file():
            try:
                t = cls.load(path)
            except ValueError as e:
                log.warning("%s; building it again", e)
                continue
            if (t.n_runs, t.n_sigma) == key:
                _TABLES[(what, key)] = t
                return t
            log.warning("%s: holds n_runs %d, n_sigma %g; building it again", path,
                        t.n_runs, t.n_sigma)
    about = ("once" if not seconds else f"about {seconds:.0f} s" if seconds < 90
             else f"about {seconds / 60:.0f} min")
    log.warning("building %s for n_runs=%d, n_sigma=%g (%s, then cached), cache: %s", what,
                key[0], key[1], about, cache_dir() / name)
    started = time.monotonic()
    t = build(_progress(what, key, started))
    try:
        cache_dir().mkdir(parents=True, exist_ok=True)
        tmp = cache_dir() / f".{name}.{os.getpid()}.npz"
        t.save(tmp)
        os.replace(tmp, cache_dir() / name)
    except OSError as e:
        log.warning("could not cache the %s in %s (%s)", what, cache_dir(), e)
    _TABLES[(what, key)] = t
    return t


#: CPU seconds per run of the test to build a pass table of :data:`BUILD_N_TESTS` tests an
#: entry (one core, 2026: 2.5 min for 30 runs); the log's estimate.
BUILD_S_PER_RUN = 5.0
#: The ``(n_runs, n_sigma)`` of the pass tables shipped in ``data/``
#: (``tools/build_pass_table.py`` builds them).
SHIPPED = ((30, 1.0), (30, 2.0), (30, 3.0))


def table_for(n_runs: int, n_sigma: float) -> PassTable:
    """The pass table of ``(n_runs, n_sigma)`` (:func:`provide_table`): shipped for 30 runs at
    1, 2 and 3 sigma (:data:`SHIPPED`), else cached, else built now (about
    :data:`BUILD_S_PER_RUN` s per run of the test: 2.5 min for 30 runs, from
    :func:`table_seed`, :data:`BUILD_N_TESTS` tests an entry), with its progress logged."""
    n = _check(n_runs, n_sigma)
    key = (n, float(n_sigma))
    return provide_table("pass table", PassTable, table_file_name(*key), key,
                         lambda progress: PassTable.build(table_seed(*key), n, key[1],
                                                          n_tests=BUILD_N_TESTS,
                                                          progress=progress),
                         seconds=BUILD_S_PER_RUN * n)
