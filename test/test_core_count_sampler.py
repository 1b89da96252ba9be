"""The count-level sampler draws every cell of every run independently Poisson with its mean.

counts._sample_cells takes shortcuts (one Poisson total per run block split into its cells
by coin flips and bit-sliced random words, a sparse excess where the means move over the
runs, direct draws for large means); each regime is checked here against the plain law:
per-cell means and variances, no correlation between cells or runs, and the distribution of
single cells and of group totals against the Poisson pmf (chi-square).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bellshadow_ros.core.physics import rates, sampler, tables
from bellshadow_ros.core.physics.bell import Settings

GROUPS = [np.array([0, 3, 4, 7, 8, 11, 13, 14]), np.array([1, 2, 5, 6, 9, 10, 12, 15])]


def _chi2_pvalue(x, mean):
    """Chi-square p-value of integer samples ``x`` against Poisson(mean), tails pooled."""
    k_lo, k_hi = int(stats.poisson.ppf(1e-3, mean)), int(stats.poisson.ppf(1 - 1e-3, mean))
    edges = np.arange(k_lo, k_hi + 2)
    obs = np.histogram(np.clip(x, k_lo, k_hi), bins=edges - 0.5)[0]
    p = stats.poisson.pmf(edges[:-1], mean)
    p[0], p[-1] = stats.poisson.cdf(k_lo, mean), stats.poisson.sf(k_hi - 1, mean)
    exp = p * x.size
    keep = exp >= 5  # pool sparse bins into their neighbours
    obs_k = np.add.reduceat(obs, np.flatnonzero(keep)) if keep.any() else obs
    exp_k = np.add.reduceat(exp, np.flatnonzero(keep)) if keep.any() else exp
    if obs_k.size < 2:
        return 1.0
    return stats.chisquare(obs_k, exp_k * obs_k.sum() / exp_k.sum()).pvalue


def _check_law(x, lam):
    """x: int (N, R, cells) draws, lam: (N, R, cells) means (N points x R runs)."""
    flat_x = x.reshape(-1, x.shape[-1]).astype(float)
    flat_l = lam.reshape(-1, lam.shape[-1])
    n = flat_x.shape[0]
    # standardised residuals: mean 0, variance 1 for every cell if each is Poisson(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(flat_l > 0, (flat_x - flat_l) / np.sqrt(flat_l), 0.0)
    assert (flat_x[flat_l == 0] == 0).all()
    live = (flat_l > 0).all(axis=0)
    zl = z[:, live]
    assert np.abs(zl.mean(axis=0)).max() < 5.0 / np.sqrt(n)
    # variance of a standardised Poisson: 1; its sample variance has SE ~ sqrt((2 + 1/lam) / n)
    se = np.sqrt((2.0 + 1.0 / flat_l[:, live].min()) / n)
    assert np.abs(zl.var(axis=0) - 1.0).max() < 6.0 * se
    if flat_l[:, live].min() < 0.2:
        return  # products of two rare counts are too heavy-tailed for a 5-sigma bound
    c = np.corrcoef(zl.T)
    off = c[~np.eye(c.shape[0], dtype=bool)]
    assert np.abs(off).max() < 5.0 / np.sqrt(n)
    # neighbouring runs of one cell are uncorrelated too
    zr = np.where(lam > 0, (x - lam) / np.sqrt(np.where(lam > 0, lam, 1.0)), 0.0)
    if x.shape[1] > 1:
        r = np.mean(zr[:, 1:, :] * zr[:, :-1, :], axis=(0, 1))
        assert np.abs(r[live]).max() < 5.0 / np.sqrt(x.shape[0] * (x.shape[1] - 1))


@pytest.mark.parametrize("lam_lo, lam_hi", [
    (0.003, 0.02),   # almost always empty: the whole-Earth night side
    (0.4, 1.5),      # bit-sliced split of small totals
    (3.0, 9.0),      # totals above 64: coin-flip halving (multi-word popcount) first
    (20.0, 40.0),    # totals above 512 at the top levels: rng.binomial halving
    (70.0, 300.0),   # above _DIRECT_MIN_MEAN: one Poisson per cell
])
def test_constant_means_each_cell_poisson(lam_lo, lam_hi):
    rng = np.random.default_rng(11)
    n_points, n_runs = 400, 30
    lam = np.stack([np.full((n_points, n_runs), lam_hi), np.full((n_points, n_runs), lam_lo)])
    x = sampler.sample_cells(rng, list(lam), GROUPS, 16)
    assert x.shape == (n_points, n_runs, 16) and x.dtype == np.int64
    full = np.empty((n_points, n_runs, 16))
    for g, m in zip(GROUPS, lam):
        full[..., g] = m[..., None]
    _check_law(x, full)
    for g, m in zip(GROUPS, (lam_hi, lam_lo)):
        assert _chi2_pvalue(x[..., g[0]].ravel(), m) > 1e-4
        assert _chi2_pvalue(x[..., g].sum(axis=-1).ravel(), 8 * m) > 1e-4


@pytest.mark.parametrize("offset, slope", [(1.0, 1e-4), (1.0, 0.05), (0.0, 0.05), (1.0, 3.0)])
def test_means_moving_over_the_runs(offset, slope):
    """Means changing over the runs (the geometry of a pass): a sparse excess above each run
    block's smallest mean (small slopes, and a ramp from zero where the excess is all there
    is) and, where the excess is large, each run on its own (slope 3)."""
    rng = np.random.default_rng(12)
    n_points, n_runs = 600, 30
    scale = np.linspace(0.2, 6.0, n_points)[:, None] if offset else np.full((n_points, 1), 0.05)
    ramp = offset + slope * (np.arange(n_runs)[None, :] + 0.5) / n_runs
    if not offset:
        ramp = ramp / slope  # from 0.05 / 60 to 0.05 * 59 / 60: the excess is all there is
    lam = [scale * ramp, 0.3 * scale * ramp[:, ::-1]]
    x = sampler.sample_cells(rng, lam, GROUPS, 16)
    full = np.empty((n_points, n_runs, 16))
    for g, m in zip(GROUPS, lam):
        full[..., g] = m[..., None]
    _check_law(x, full)
    # the run-to-run trend is reproduced: the count per run (all points and cells of a group)
    # against its mean, within 5 sigma in every run
    for g, m in zip(GROUPS, lam):
        per_run = x[..., g].sum(axis=(0, 2))
        expect = 8 * m.sum(axis=0)
        assert np.abs(per_run - expect).max() < 5 * np.sqrt(expect.max()), (per_run, expect)


def test_mixed_points_and_odd_run_counts():
    """Empty, small, large and direct points side by side; run counts that are not a power of
    two (blocks 16 + 4 + 1) and one run; single-cell groups (unequal setting probabilities)."""
    rng = np.random.default_rng(13)
    lam_pts = np.array([0.0, 1e-3, 0.5, 4.0, 30.0, 150.0] * 100)
    for n_runs in (21, 1):
        lam = [np.repeat(lam_pts[:, None], n_runs, 1), np.repeat(0.5 * lam_pts[:, None], n_runs, 1)]
        x = sampler.sample_cells(rng, lam, GROUPS, 16)
        full = np.empty((lam_pts.size, n_runs, 16))
        for g, m in zip(GROUPS, lam):
            full[..., g] = m[..., None]
        assert (x[lam_pts == 0] == 0).all()
        for v in (0.5, 4.0, 30.0, 150.0):
            sel = lam_pts == v
            _check_law(x[sel], full[sel])
    st = Settings((0.0, 45.0), (-22.5, 22.5), (0.7, 0.3), (0.6, 0.4))
    tab = tables.sample_tables(rng, 0.5, 0.02, 100.0, 1e3, 2e-3, 20000, st)
    r = rates.coincidence_rates(0.5, 0.02, 100.0, 1e3)
    m = rates.cell_means(r.true_hz * 2e-3, r.accidental_hz * 2e-3, st)
    _check_law(tab.reshape(1, 20000, 16), np.broadcast_to(m.reshape(1, 1, 16), (1, 20000, 16)))


def test_per_run_tables_follow_cell_means():
    """sample_tables(per_run=True) with a moving link: each run's cells have cell_means."""
    rng = np.random.default_rng(14)
    st = Settings.chsh()
    n_runs = 30
    eta_b = np.linspace(2e-3, 3e-3, n_runs)[None, :] * np.linspace(0.5, 1.5, 500)[:, None]
    tab = tables.sample_tables(rng, 0.5, eta_b, 100.0, 2e3, 1e-3, n_runs, st, per_run=True)
    r = rates.coincidence_rates(0.5, eta_b, 100.0, 2e3)
    m = rates.cell_means(r.true_hz * 1e-3, r.accidental_hz * 1e-3, st)
    _check_law(tab.reshape(500, n_runs, 16), m.reshape(500, n_runs, 16))


def test_split_helpers_exact_small_cases():
    """Coin-flip halves of n: Binomial(n, 1/2) for one-word, multi-word and rng.binomial n;
    the bit-sliced split conserves every total and is uniform over its parts."""
    rng = np.random.default_rng(15)
    for n in (1, 37, 64, 65, 200, 512, 513, 5000):
        h = sampler._binomial_half(rng, np.full(20000, n, dtype=np.uint64)).astype(float)
        assert abs(h.mean() - n / 2) < 5 * np.sqrt(n / 4 / h.size)
        assert abs(h.var() / (n / 4) - 1) < 6 * np.sqrt(2 / h.size)
        assert h.min() >= 0 and h.max() <= n
    tot = rng.integers(0, 65, 5000).astype(np.uint64)
    parts = sampler._bitslice_split(rng, tot, 3)
    assert parts.shape == (8, 5000)
    np.testing.assert_array_equal(parts.sum(axis=0), tot.astype(np.int64))
    frac = parts.sum(axis=1) / tot.sum()
    assert np.abs(frac - 1 / 8).max() < 5 * np.sqrt(1 / 8 * 7 / 8 / tot.sum())
    big = np.array([0, 64, 65, 3000, 100000], dtype=np.uint64)
    s = sampler._split_equal(rng, big, 5)
    np.testing.assert_array_equal(s.sum(axis=0), big.astype(np.int64))


def test_pair_tables_have_the_law_of_summed_full_tables():
    """sample_tables(pairs=True): each setting pair's equal- and opposite-outcome counts are
    Poisson with the summed means of their two cells; bell_test on pair tables gives exactly
    the result of bell_test on the full tables they sum."""
    rng = np.random.default_rng(16)
    st = Settings.chsh()
    n_runs = 30
    eta_b = np.linspace(2e-3, 3e-3, n_runs)[None, :] * np.linspace(0.2, 2.0, 600)[:, None]
    tab = tables.sample_tables(rng, 0.5, eta_b, 100.0, 2e3, 1e-3, n_runs, st, per_run=True,
                               pairs=True)
    assert tab.shape == (600, n_runs, 2, 2, 2)
    r = rates.coincidence_rates(0.5, eta_b, 100.0, 2e3)
    h = rates.half_cell_means(r.true_hz * 1e-3, r.accidental_hz * 1e-3, st)
    _check_law(tab.reshape(600, n_runs, 8), 2.0 * h.reshape(600, n_runs, 8))
    from bellshadow_ros.core.physics import bell
    full = tables.sample_tables(rng, 0.5, eta_b, 100.0, 2e3, 1e-3, n_runs, st, per_run=True)
    st_key = Settings((0.0, 45.0), (0.0, 22.5), key_a=(0,), key_b=(0,))
    for settings in (st, st_key):
        a = bell.bell_test(full, settings, 1.0, 1e-3)
        b = bell.bell_test(bell.pair_counts(full, settings), settings, 1.0, 1e-3, pairs=True)
        for f in ("s", "defined", "s_mean", "s_sigma", "n_undefined", "passed", "qber",
                  "qber_run_mean", "n_key", "coincidences_per_run", "coincidence_rate_hz"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert np.isfinite(a.qber).all()


def test_a_32_bit_generator_gives_the_same_law():
    """MT19937's raw words carry 32 random bits: the samplers join two (core.randbits), so
    coin-flip halves, bit-sliced splits and whole tables keep their law."""
    rng = np.random.Generator(np.random.MT19937(17))
    for n in (64, 200):
        h = sampler._binomial_half(rng, np.full(20000, n, dtype=np.uint64)).astype(float)
        assert abs(h.mean() - n / 2) < 5 * np.sqrt(n / 4 / h.size)
        assert abs(h.var() / (n / 4) - 1) < 6 * np.sqrt(2 / h.size)
    parts = sampler._bitslice_split(rng, np.full(5000, 64, dtype=np.uint64), 3)
    frac = parts.sum(axis=1) / parts.sum()
    assert np.abs(frac - 1 / 8).max() < 5 * np.sqrt(1 / 8 * 7 / 8 / parts.sum())
    lam = np.stack([np.full((400, 30), 3.0), np.full((400, 30), 0.7)])
    x = sampler.sample_cells(rng, list(lam), GROUPS, 16)
    full = np.empty((400, 30, 16))
    for g, m in zip(GROUPS, lam):
        full[..., g] = m[..., None]
    _check_law(x, full)


def test_two_word_bitslice_split_is_multinomial():
    """Bit-sliced splits of totals up to 128 items (masks of two words): every total is
    conserved and each part of ``n`` items split 4 ways is Binomial(n, 1/4), parts
    negatively correlated as a multinomial's (cov = -n / 16)."""
    rng = np.random.default_rng(18)
    n = np.full(40000, 100, dtype=np.uint64)
    parts = sampler._bitslice_split(rng, n, 2).astype(float)
    assert parts.shape == (4, 40000)
    np.testing.assert_array_equal(parts.sum(axis=0), 100.0)
    m, v = 100 / 4, 100 * 3 / 16
    assert np.abs(parts.mean(axis=1) - m).max() < 5 * np.sqrt(v / n.size)
    assert np.abs(parts.var(axis=1) / v - 1).max() < 6 * np.sqrt(2 / n.size)
    cov = np.cov(parts)[0, 1:]
    assert np.abs(cov + 100 / 16).max() < 6 * v * np.sqrt(2 / n.size)
    tot = rng.integers(0, 129, 5000).astype(np.uint64)
    s = sampler._bitslice_split(rng, tot, 3)
    np.testing.assert_array_equal(s.sum(axis=0), tot.astype(np.int64))
    frac = s.sum(axis=1) / tot.sum()
    assert np.abs(frac - 1 / 8).max() < 5 * np.sqrt(1 / 8 * 7 / 8 / tot.sum())
    # mostly one-word totals and a few wider ones (split on their own): the same law
    tot = rng.poisson(40.0, 40000).astype(np.uint64)
    wide = tot > 64
    assert 0 < wide.sum() < tot.size / 8
    s = sampler._bitslice_split(rng, tot, 2).astype(float)
    np.testing.assert_array_equal(s.sum(axis=0), tot.astype(float))
    for sel in (wide, ~wide):
        n_sel = tot[sel].astype(float)
        z = (s[:, sel] - n_sel / 4) / np.sqrt(n_sel * 3 / 16)
        assert np.abs(z.mean(axis=1)).max() < 5 / np.sqrt(sel.sum())
        assert np.abs(z.var(axis=1) - 1).max() < 6 * np.sqrt(2 / sel.sum())


@pytest.mark.parametrize("lam_lo, lam_hi", [(5.0, 9.0), (60.0, 90.0)])
def test_per_run_totals_where_run_blocks_would_be_large(lam_lo, lam_hi):
    """Run blocks whose group total would pass _BLOCK_TOTAL_MAX draw each run's group total
    (and split it into the cells) instead: each cell Poisson with its mean, independently,
    in blocks of 16 + 8 + 4 + 2 runs, with a slowly moving geometry too."""
    rng = np.random.default_rng(19)
    assert 8 * 16 * lam_lo > sampler._BLOCK_TOTAL_MAX and lam_hi < sampler._DIRECT_MIN_MEAN
    n_points, n_runs = 600, 30
    drift = 1.0 + 1e-3 * np.arange(n_runs)[None, :] / n_runs
    lam = [np.full((n_points, 1), lam_hi) * drift, np.full((n_points, 1), lam_lo) * drift]
    x = sampler.sample_cells(rng, lam, GROUPS, 16)
    full = np.empty((n_points, n_runs, 16))
    for g, m in zip(GROUPS, lam):
        full[..., g] = m[..., None]
    _check_law(x, full)
    for g, m in zip(GROUPS, (lam_hi, lam_lo)):
        assert _chi2_pvalue(x[:, 0, g[0]], m) > 1e-4
        assert _chi2_pvalue(x[:, :16, g].sum(axis=(1, 2)), 8 * 16 * m * (1 + 1e-3 * 7.5 / 30)) \
            > 1e-4


def test_integer_chsh_equals_the_matrix_product():
    """bell.chsh / bell_test on integer tables (exact int64 sums, in cache-sized blocks) give
    exactly what the float matrix product gives on the same tables as floats."""
    from bellshadow_ros.core.physics import bell
    rng = np.random.default_rng(20)
    for st in (Settings.chsh(), Settings.qkd()):
        eta_b = np.linspace(1e-4, 0.05, 7000).reshape(100, 70)
        tab = tables.sample_tables(rng, 0.5, eta_b, 100.0, 2e3, 1e-3, 30, st)
        s_int, d_int = bell.chsh(tab, st)
        s_flt, d_flt = bell.chsh(tab.astype(float), st)
        np.testing.assert_array_equal(s_int, s_flt)
        np.testing.assert_array_equal(d_int, d_flt)
        assert (~d_int).any() and d_int.any()
        a = bell.bell_test(tab, st, 1.0, 1e-3)
        b = bell.bell_test(bell.pair_counts(tab, st).astype(float), st, 1.0, 1e-3, pairs=True)
        for f in ("s", "s_mean", "s_sigma", "coincidences_per_run", "n_undefined"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
