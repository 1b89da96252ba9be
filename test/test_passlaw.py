"""The law of a CHSH verdict from (lam, c): exact run moments, the normal regime against the
count sampler's Monte Carlo, and the properties a pass probability must have."""

import numpy as np
import pytest
from scipy import optimize, stats

from bellshadow_ros.core.physics.bell import Settings, bell_test
from bellshadow_ros.core.shadow.passlaw import (
    LAM_NORMAL,
    PassTable,
    correlator_of,
    mean_inverse_count,
    pass_probability,
    pass_probability_monte_carlo,
    pass_probability_normal,
    run_moments,
)


@pytest.mark.parametrize("lam", [1e-6, 5e-4, 2e-3, 0.3, 2.0, 17.0, 650.0, 750.0, 4000.0])
def test_the_mean_inverse_count_equals_the_sum_over_the_poisson_law(lam):
    n = np.arange(1, int(lam + 40 * np.sqrt(lam) + 60))
    pmf = stats.poisson.pmf(n, lam)
    assert float(mean_inverse_count(lam)) == pytest.approx((pmf / n).sum() / pmf.sum(),
                                                           rel=1e-9)


def test_run_moments_equal_the_enumerated_law_of_a_run():
    lam, c = 2.5, 0.62
    # one term, E = (X - Y) / (X + Y), X ~ Poisson(lam (1 + c) / 2), Y ~ Poisson(lam (1 - c) / 2)
    k = np.arange(0, 60)
    px = stats.poisson.pmf(k, lam * (1 + c) / 2)[:, None]
    py = stats.poisson.pmf(k, lam * (1 - c) / 2)[None, :]
    joint = px * py
    x, y = np.meshgrid(k, k, indexing="ij")
    defined = (x + y) > 0
    e = np.where(defined, (x - y) / np.where(defined, x + y, 1), 0.0)
    p_def_term = joint[defined].sum()
    mean = (joint * e)[defined].sum() / p_def_term
    var = (joint * (e - mean) ** 2)[defined].sum() / p_def_term
    p_def, mu, sigma = run_moments(lam, c)
    assert float(p_def) == pytest.approx(p_def_term ** 4, rel=1e-12)
    assert float(mu) == pytest.approx(4 * mean, rel=1e-12)      # E[E | defined] = c exactly
    assert float(sigma) == pytest.approx(np.sqrt(4 * var), rel=1e-10)


def test_pass_probability_is_a_probability_monotone_in_counts_and_correlation():
    lam = np.geomspace(0.01, 1e5, 400)[:, None]
    c = np.linspace(0.0, 1.0, 301)[None, :]
    p = pass_probability_normal(lam, c, 30, 1.0)
    assert p.shape == (400, 301) and np.all((p >= 0) & (p <= 1))
    # more coincidences (longer t_acq, a brighter source) never lower it, nor a better source
    assert np.all(np.diff(p, axis=0)[:, c[0] > 0.5] >= -1e-12)
    assert np.all(np.diff(p, axis=1) >= -1e-12)
    # S = 4c on average: no pass without c > 1/2, none without coincidences, sure with many
    assert np.all(p[:, c[0] <= 0.48] < 1e-6)
    assert np.all(p[lam[:, 0] < 0.5] < 1e-6)
    assert float(pass_probability_normal(1e5, 0.7, 30, 1.0)) == pytest.approx(1.0)


def test_the_monte_carlo_is_the_shadows_verdict_on_poisson_pair_tables():
    """The same draws through :func:`bell_test` with full CHSH settings give the same S: the
    favourable outcome of each term is where S's sign wants it."""
    rng = np.random.default_rng(3)
    p, se = pass_probability_monte_carlo(rng, 1e5, 1 / np.sqrt(2), 30, 1.0, 200)
    assert p == 1.0
    p, _ = pass_probability_monte_carlo(rng, 1e5, 0.45, 30, 1.0, 200)
    assert p == 0.0
    a = pass_probability_monte_carlo(np.random.default_rng(9), 40.0, 0.58, 30, 1.0, 500)
    b = pass_probability_monte_carlo(np.random.default_rng(9), 40.0, 0.58, 30, 1.0, 500)
    assert a == b
    res = bell_test(np.zeros((1, 30, 2, 2, 2), int), Settings.chsh(), 1.0, pairs=True)
    assert not res.passed[0]


@pytest.mark.parametrize("lam,tol", [(1000.0, 0.01), (100.0, 0.015), (30.0, 0.03)])
def test_the_normal_regime_agrees_with_the_count_sampler_to_its_stated_accuracy(lam, tol):
    """Its error, measured by bench/bench_passlaw.py: at most 0.01 at 30 to 100, 0.003 from
    1000 on."""
    rng = np.random.default_rng(int(lam))
    for target in (0.1, 0.5, 0.9):
        c = optimize.brentq(lambda c, t=target: float(
            pass_probability_normal(lam, c, 30, 1.0)) - t, 0.3, 0.99)
        p, se = pass_probability_monte_carlo(rng, lam, c, 30, 1.0, 6000)
        assert abs(p - target) < tol + 4 * se, (lam, target, c, p, se)


def test_bad_parameters_are_refused_with_their_name():
    with pytest.raises(ValueError, match="lam"):
        pass_probability_normal(-1.0, 0.5, 30, 1.0)
    with pytest.raises(ValueError, match="c must"):
        pass_probability_normal(10.0, 1.5, 30, 1.0)
    with pytest.raises(ValueError, match="n_runs"):
        pass_probability_normal(10.0, 0.5, 1, 1.0)
    with pytest.raises(ValueError, match="n_sigma"):
        pass_probability_normal(10.0, 0.5, 30, float("nan"))


@pytest.fixture(scope="module")
def small_table():
    """A coarse table (5 runs, 1500 tests a node): seconds to build; the default's grid is finer."""
    return PassTable.build(np.random.default_rng(21), 5, 1.0, n_tests=1500, n_lam=7,
                           nc_step=0.5)


def test_the_noncentrality_grid_maps_back_to_correlators_exactly():
    for lam in (0.5, 3.0, 100.0, 5000.0):
        nc = np.linspace(-3.0, 15.0, 13)
        _, mu, sigma = run_moments(lam, correlator_of(lam, nc, 30))
        np.testing.assert_allclose((mu - 2.0) * np.sqrt(30) / sigma, nc, atol=1e-9)


def test_the_table_gives_the_count_samplers_law_where_the_normal_regime_does_not(small_table):
    """At a few coincidences per setting pair and run (a shadow's edge) the table agrees with
    fresh Monte Carlo within its accuracy; the normal regime errs by more in sum."""
    rng = np.random.default_rng(22)
    err_table, err_normal = [], []
    for lam in (7.0, 15.0, 40.0):
        for target in (0.2, 0.5, 0.8):
            c = optimize.brentq(lambda c, t=target: float(
                pass_probability(lam, c, small_table)) - t, 0.0, 0.99999)
            p, se = pass_probability_monte_carlo(rng, lam, c, 5, 1.0, 8000)
            assert abs(p - target) < 0.03 + 4 * se, (lam, target, c, p, se)
            err_table.append(abs(p - target))
            err_normal.append(abs(p - float(pass_probability_normal(lam, c, 5, 1.0))))
    assert sum(err_table) < sum(err_normal), (err_table, err_normal)


def test_table_probabilities_are_probabilities_monotone_in_counts_and_correlation(small_table):
    lam = np.geomspace(0.05, 5e3, 200)[:, None]
    c = np.linspace(0.0, 1.0, 201)[None, :]
    p = pass_probability(lam, c, small_table)
    assert np.all((p >= 0) & (p <= 1))
    assert np.all(np.diff(p, axis=1) >= -1e-12)
    # in lam across the table's rows: monotone up to the table's own Monte Carlo noise (its
    # rows are independent estimates; measured here: at most 3e-4 against)
    assert np.all(np.diff(p[lam[:, 0] < LAM_NORMAL], axis=0)[:, c[0] > 0.5] >= -1e-3)
    # no "no pass below c = 1/2" here: with 5 runs of a few coincidences the strict rule still
    # passes about 2 % of the tests at c = 0.45 (lam ~ 5; the Monte Carlo agrees)
    assert np.all(p[:, c[0] <= 0.2] < 1e-3)


def test_a_table_built_on_demand_is_cached_and_a_broken_cache_rebuilt(tmp_path, monkeypatch,
                                                                       caplog):
    from bellshadow_ros.core.shadow import passlaw
    monkeypatch.setenv("BELLSHADOW_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(passlaw, "BUILD_N_TESTS", 40)
    monkeypatch.setattr(passlaw, "_TABLES", {})
    first = passlaw.table_for(3, 1.5)
    path = tmp_path / passlaw.table_file_name(3, 1.5)
    assert path.is_file() and (first.n_runs, first.n_sigma, first.n_tests) == (3, 1.5, 40)
    monkeypatch.setattr(passlaw, "_TABLES", {})
    again = passlaw.table_for(3, 1.5)              # read back, not rebuilt: the same entries
    np.testing.assert_array_equal(again.p, first.p)
    path.write_bytes(b"not a table")
    monkeypatch.setattr(passlaw, "_TABLES", {})
    with caplog.at_level("WARNING"):
        rebuilt = passlaw.table_for(3, 1.5)
    assert "not a pass-probability table" in caplog.text
    np.testing.assert_array_equal(rebuilt.p, first.p)     # same seed, same table


@pytest.mark.parametrize("kind", ["pass", "swap"])
def test_a_table_built_on_demand_says_how_long_where_it_goes_and_how_far_it_is(
        tmp_path, monkeypatch, caplog, kind):
    """The first use of settings no shipped table covers builds one (minutes at 30 runs):
    one line says so, with the estimate and the cache file, then its progress by tenths."""
    from bellshadow_ros.core.shadow import passlaw, swaplaw
    monkeypatch.setenv("BELLSHADOW_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(passlaw, "BUILD_N_TESTS", 40)
    monkeypatch.setattr(swaplaw, "SWAP_N_TESTS", 20)
    monkeypatch.setattr(passlaw, "_TABLES", {})
    with caplog.at_level("WARNING", logger="bellshadow.passlaw"):
        if kind == "pass":
            passlaw.table_for(3, 1.5)
            what, name, est = "pass table", passlaw.table_file_name(3, 1.5), "about 15 s"
        else:
            swaplaw.swap_table_for(3, 1.5)
            what, name, est = ("swap pass table", swaplaw.swap_table_file_name(3, 1.5),
                               "about 36 s")
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0] == (f"building {what} for n_runs=3, n_sigma=1.5 ({est}, then cached), "
                        f"cache: {tmp_path / name}")
    progress = lines[1:]
    assert len(progress) >= 10, lines
    pcts = [int(line.split(": ")[1].split("%")[0]) for line in progress]
    assert all(line.startswith(f"{what} for n_runs=3, n_sigma=1.5: ") for line in progress)
    assert pcts == sorted(pcts) and pcts[-1] == 100 and " rows, " in progress[-1]
    assert (tmp_path / name).is_file()
    caplog.clear()
    monkeypatch.setattr(passlaw, "_TABLES", {})
    with caplog.at_level("WARNING", logger="bellshadow.passlaw"):   # cached: no build
        (passlaw.table_for if kind == "pass" else swaplaw.swap_table_for)(3, 1.5)
    assert caplog.records == []


def test_the_common_settings_ship_their_tables(tmp_path, monkeypatch, caplog):
    """30 runs at 1, 2 and 3 sigma: read from the package, nothing built, nothing cached."""
    from bellshadow_ros.core.shadow import passlaw
    monkeypatch.setenv("BELLSHADOW_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(passlaw, "_TABLES", {})
    with caplog.at_level("WARNING", logger="bellshadow.passlaw"):
        for n_runs, n_sigma in passlaw.SHIPPED:
            t = passlaw.table_for(n_runs, n_sigma)
            assert (t.n_runs, t.n_sigma, t.n_tests) == (n_runs, n_sigma, passlaw.SHIPPED_N_TESTS)
            path = passlaw._DATA / passlaw.table_file_name(n_runs, n_sigma)
            assert path.stat().st_size < 50_000
            np.testing.assert_array_equal(t.p, PassTable.load(path).p)
    assert (2.0 in [s for _, s in passlaw.SHIPPED]) and (3.0 in [s for _, s in passlaw.SHIPPED])
    assert caplog.records == [] and not (tmp_path / "cache").exists()
