"""Tests of the physics core: channel, noise, clicks, coincidences, counts, Bell statistics.

All randomness comes from seeded ``numpy.random.Generator`` s.  Statistical
assertions state their test and level; see the equivalence test for the
two-sample tests (Welch t-test for means, Brown-Forsythe for spreads).
"""

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO
from scipy import stats

from bellshadow_ros.core.earth.time import timescale
from bellshadow_ros.core.physics import (
    bell,
    channel,
    click_draws,
    clicks,
    coincidence,
    noise,
    rates,
    scenarios,
    streams,
    tables,
)
from bellshadow_ros.core.physics.bell import Settings

SQRT8 = 2.0 * np.sqrt(2.0)


# ---------------------------------------------------------------- channel (§2)

def test_eta_fs_hand_values():
    # Downlink, w0 = 0.10 m, r = 0.60 m, lambda = 810 nm, L = 500 km:
    #   zR = pi * 0.1**2 / 810e-9 = 0.0314159 / 8.1e-7 = 38785.1 m
    #   w  = 0.1 * sqrt(1 + (5e5 / 38785.1)**2) = 0.1 * sqrt(1 + 166.19) = 1.29303 m
    #   eta_fs = 1 - exp(-2 * 0.36 / 1.29303**2) = 1 - exp(-0.430642) = 0.34991
    assert channel.rayleigh_range_m(0.10, 810e-9) == pytest.approx(38785.1, rel=1e-5)
    assert channel.beam_radius_m(500e3, 0.10) == pytest.approx(1.29303, rel=1e-5)
    assert channel.eta_fs(500e3, 0.10, 0.60) == pytest.approx(0.34991, rel=1e-4)
    # Uplink, w0 = 0.60 m, r = 0.10 m: zR = pi * 0.36 / 8.1e-7 = 1.396263e6 m,
    #   w = 0.6 * sqrt(1 + 0.358099**2) = 0.637310 m,
    #   eta_fs = 1 - exp(-2 * 0.01 / 0.406164) = 1 - exp(-0.0492412) = 0.048049
    assert channel.eta_fs(500e3, 0.60, 0.10) == pytest.approx(0.048049, rel=1e-4)
    # broadcasting over arrays
    out = channel.eta_fs(np.array([[500e3], [1000e3]]), 0.1, np.array([0.3, 0.6]))
    assert out.shape == (2, 2) and out[0, 1] == pytest.approx(0.34991, rel=1e-4)
    assert out[1, 1] < out[0, 1]


def test_eta_atm_hand_values():
    # sec z: z = 60 deg -> X = 2 -> 0.5**2 = 0.25; zenith -> 0.5; horizon and below -> 0
    assert channel.eta_atm(np.radians(60.0)) == pytest.approx(0.25)
    assert channel.eta_atm(0.0) == pytest.approx(0.5)
    assert channel.eta_atm(np.radians([90.0, 100.0])).tolist() == [0.0, 0.0]
    # Kasten-Young: X(0) = 1 / (1 + 0.50572 * 96.07995**-1.6364) = 1 / (1 + 0.000288) = 0.99971
    #               X(90 deg) = 1 / (0.50572 * 6.07995**-1.6364) = 1 / (0.50572 * 0.052149) = 37.92
    assert channel.air_mass(0.0, "kasten_young") == pytest.approx(0.99971, rel=1e-5)
    assert channel.air_mass(np.radians(89.999999), "kasten_young") == pytest.approx(37.92, rel=1e-3)
    assert channel.eta_atm(np.radians(89.9), 0.5, "kasten_young") > 1e-12  # bounded
    with pytest.raises(ValueError, match="model"):
        channel.air_mass(0.1, "bogus")


def test_uplink_weaker_than_downlink():
    hw = channel.Hardware()
    rng_m = np.array([500e3, 1000e3, 2000e3])
    z = np.radians([0.0, 50.0, 70.0])
    down = scenarios.single_downlink(rng_m, z, hw)
    up = scenarios.single_uplink(rng_m, z, hw)
    eta_down = down.eta_a * down.eta_b
    eta_up = up.eta_a * up.eta_b
    assert np.all(eta_up < eta_down)
    # the paper's eta_down = eta_fs eta_atm kappa_sat kappa_gs at zenith: 0.34991 * 0.5 * 0.25
    assert eta_down[0] == pytest.approx(0.34991 * 0.5 * 0.25, rel=1e-4)
    # double downlink: no sat_detector_efficiency anywhere
    dd = scenarios.double_downlink(500e3, 0.0, 500e3, 0.0, hw)
    assert dd.eta_a == pytest.approx(0.34991 * 0.5 * 0.5, rel=1e-4)


# ---------------------------------------------------------------- noise (§3)

def test_noise_rates_and_sun():
    assert noise.noise_rate_hz(1e3, 100.0, receives=True) == pytest.approx(1100.0)
    assert noise.noise_rate_hz(1e3, 100.0, receives=False) == pytest.approx(100.0)
    with pytest.raises(ValueError, match="background_rate_hz"):
        noise.noise_rate_hz(-1.0, 100.0)
    bkg = noise.background_from_sun_hz(np.radians([-30.0, -9.0, 10.0]), night_hz=1e3, day_hz=1e5)
    assert bkg[0] == pytest.approx(1e3) and bkg[2] == pytest.approx(1e5)
    assert bkg[1] == pytest.approx(1e4, rel=1e-9)  # halfway through twilight, geometric
    ts = timescale()
    t = ts.utc(2024, 6, 20, 12, 0)
    # near the June solstice at 12:00 UTC the Sun is close to the zenith at (23.4 N, ~2 E)
    el = noise.sun_elevation_rad(t, np.array([23.44, -66.0, 0.0]), np.array([2.0, 2.0, 180.0]))
    assert np.degrees(el[0]) > 85.0
    assert np.degrees(el[1]) < 1.0    # polar night in the south
    assert np.degrees(el[2]) < -60.0  # antipodal meridian, midnight


# ---------------------------------------------------------------- settings and S (§3, §4)

def test_ideal_singlet_and_settings_order():
    st = Settings.chsh()
    assert bell.ideal_chsh(st) == pytest.approx(SQRT8)  # S = -(E11 + E12 - E21 + E22)
    raw = bell.correlation(st)
    assert raw[0, 0] + raw[0, 1] - raw[1, 0] + raw[1, 1] == pytest.approx(-SQRT8)
    wrong = Settings.chsh(angles_b_deg=(22.5, -22.5))  # b1 = +22.5 first
    assert abs(bell.ideal_chsh(wrong)) < 1e-12
    rng = np.random.default_rng(11)
    tab = tables.sample_tables(rng, 1.0, 1.0, 0.0, 0.0, 1e-3, 200, wrong, source_rate_hz=1e6,
                               coincidence_window_s=0.0)
    s, d = bell.chsh(tab, wrong)
    assert d.all() and abs(s.mean()) < 5 * s.std(ddof=1) / np.sqrt(s.size)


def test_no_loss_no_noise_count_level():
    rng = np.random.default_rng(1)
    st = Settings.qkd()
    tab = tables.sample_tables(rng, 1.0, 1.0, 0.0, 0.0, 1e-3, 400, st, source_rate_hz=1e6,
                               coincidence_window_s=0.0)
    bt = bell.bell_test(tab, st, n_sigma=3.0, t_acq_s=1e-3)
    assert bt.n_undefined == 0 and bt.passed
    assert abs(bt.s_mean - SQRT8) < 5 * bt.s_sigma / np.sqrt(400)
    assert bt.qber == 0.0
    assert bt.coincidence_rate_hz == pytest.approx(1e6, rel=0.01)


def test_no_loss_no_noise_click_level():
    # R tau_c = 1e-5: multi-pair accidentals and double clicks are negligible here
    rng = np.random.default_rng(2)
    st = Settings.qkd()
    tabs = []
    for k in range(40):
        w = clicks.simulate_window(rng, 1.0, 1.0, 0.01, st, source_rate_hz=1e5, t_start_s=0.01 * k,
                                   light_time_b_s=1.7e-3, light_time_rate_b=-2e-5)
        tabs.append(coincidence.window_coincidences(rng, w, st, coincidence_window_s=1e-10).table)
    bt = bell.bell_test(np.array(tabs), st)
    assert bt.n_undefined == 0
    assert abs(bt.s_mean - SQRT8) < 5 * bt.s_sigma / np.sqrt(40) + 0.01
    assert bt.qber < 1e-3
    assert bt.coincidences_per_run == pytest.approx(1000, rel=0.05)


# ---------------------------------------------------------------- finite statistics (§4, §7)

def _expected_inv_n(mu):
    """E[1/N | N > 0] for N ~ Poisson(mu)."""
    k = np.arange(1, int(mu + 12 * np.sqrt(mu) + 30))
    pmf = stats.poisson.pmf(k, mu)
    return (pmf / k).sum() / pmf.sum()


@pytest.mark.parametrize("point", [
    # eta_a, eta_b, noise_a, noise_b, R, tau_c, t_acq, model, V0
    (0.5, 0.01, 100.0, 2e4, 1e7, 1e-9, 2e-3, "physical", 1.0),
    (0.5, 0.002, 100.0, 2e5, 1e7, 1e-9, 0.02, "physical", 1.0),
    (0.1, 0.05, 1e5, 5e5, 1e6, 5e-9, 0.03, "physical", 0.95),
    (0.5, 0.004, 1e3, 5e4, 1e7, 1e-9, 5e-3, "paper", 1.0),
])
def test_count_level_mean_and_sigma(point):
    """S_mean vs 2 sqrt 2 V and sigma_S vs its law.

    Given N_ij coincidences in setting pair ij, N_same is Binomial(N_ij, (1 + E_ij)/2)
    so E[E_ij | N_ij] = E_ij and Var(E_ij | N_ij) = (1 - E_ij**2)/N_ij; the four pairs
    are independent (Poisson splitting), hence exactly
    sigma_S**2 = sum_ij (1 - E_ij**2) E[1/N_ij | N_ij > 0]  (~ sum (1 - E**2)/<N_ij>).
    With n = 4000 runs: S_mean within 5 standard errors; the sample std has
    relative standard error ~ 1/sqrt(2(n-1)) = 1.1 %, we allow 6 % (> 5 SE).
    """
    ea, eb, na, nb, r, tau, t_acq, model, v0 = point
    rng = np.random.default_rng(7)
    st = Settings.chsh()
    n_runs = 4000
    tab = tables.sample_tables(rng, ea, eb, na, nb, t_acq, n_runs, st, source_rate_hz=r,
                               coincidence_window_s=tau, accidental_model=model, visibility=v0)
    link_rates = rates.coincidence_rates(ea, eb, na, nb, r, tau, model)
    v = rates.expected_visibility(link_rates, v0)
    bt = bell.bell_test(tab, st)
    assert bt.n_undefined == 0
    assert abs(bt.s_mean - SQRT8 * v) < 5 * bt.s_sigma / np.sqrt(n_runs)
    mu_pair = (link_rates.true_hz + link_rates.accidental_hz) * t_acq / 4.0
    e = bell.correlation(st, v)
    sig2 = sum((1 - e[i, j] ** 2) * _expected_inv_n(mu_pair) for i in range(2) for j in range(2))
    assert bt.s_sigma == pytest.approx(np.sqrt(sig2), rel=0.06)
    assert 0.2 < v < 1.0


def test_paper_model_rates():
    r = rates.coincidence_rates(0.5, 0.01, 100.0, 1100.0, 1e7, 1e-9, accidental_model="paper")
    assert r.true_hz == pytest.approx(1e7 * 0.5 * 0.01)
    assert r.accidental_hz == pytest.approx(0.5 * 1100 + 0.01 * 100 + 100 * 1100 / 1e7)
    p = rates.coincidence_rates(0.5, 0.01, 100.0, 1100.0, 1e7, 1e-9, accidental_model="physical")
    assert p.accidental_hz == pytest.approx((5e6 + 100) * (1e5 + 1100) * 1e-9)
    # multi-pair floor: V <= 1 / (1 + R tau_c) without any noise
    q = rates.coincidence_rates(1.0, 1.0, 0.0, 0.0, 1e7, 1e-9)
    assert rates.expected_visibility(q) == pytest.approx(1 / 1.01)


def test_strict_rule_undefined_runs():
    st = Settings.chsh()
    rng = np.random.default_rng(5)
    # 2-4 coincidences per run: many runs lack a setting pair
    tab = tables.sample_tables(rng, 1.0, 1.0, 0.0, 0.0, 3e-6, 30, st, source_rate_hz=1e6,
                               coincidence_window_s=0.0)
    bt = bell.bell_test(tab, st, n_sigma=0.0)
    s, d = bell.chsh(tab, st)
    assert bt.n_undefined == (~d).sum() > 0
    assert np.isnan(s[~d]).all()
    assert not bt.passed
    # a hand-made test: all runs perfect except one with an empty setting pair
    good = np.zeros((5, 2, 2, 2, 2), dtype=np.int64)
    good[:, :, :, 0, 1] = good[:, :, :, 1, 0] = 50
    good[:, 1, 0] = good[:, 1, 0, ::-1]  # E21 = +1
    s, d = bell.chsh(good, st)
    assert d.all() and s == pytest.approx(4.0)
    bad = good.copy()
    bad[2, 0, 1] = 0
    bt = bell.bell_test(bad, st, n_sigma=0.0)
    assert bt.n_undefined == 1 and not bt.passed and bt.s_mean == pytest.approx(4.0)


def test_qber_definition():
    st = Settings.qkd()
    t = np.zeros((st.n_a, st.n_b, 2, 2), dtype=np.int64)
    t[0, 2, 0, 0] = 3   # (0 deg, 0 deg), same outcome: error
    t[0, 2, 0, 1] = 7
    t[1, 3, 1, 0] = 10  # (45, 45), anticorrelated: fine
    t[0, 0, 0, 0] = 99  # CHSH pair: not in the key basis
    q, n_key, n_err = bell.qber(t, st)
    assert (n_key, n_err) == (20, 3) and q == pytest.approx(0.15)
    q0, n0, _ = bell.qber(np.zeros_like(t), st)
    assert np.isnan(q0) and n0 == 0
    assert np.isnan(bell.qber(np.zeros((2, 2, 2, 2), int), Settings.chsh())[0])


# ---------------------------------------------------------------- equivalence (§7)

EQUIV_POINTS = [
    # name: R, eta_a, eta_b, noise_a, noise_b, tau_c, t_acq, V0, rotation, jitter (each end)
    ("high V", 1e6, 0.5, 0.05, 100.0, 1e3, 1e-9, 0.016, 1.0, 0.0, 0.0),
    ("multi-pair", 1e7, 0.01, 0.01, 0.0, 0.0, 20e-9, 0.4, 1.0, 0.0, 0.0),
    ("multi-pair heavy", 1e7, 2e-3, 2e-3, 0.0, 0.0, 100e-9, 6.0, 1.0, 0.0, 0.0),
    ("noise dominated", 1e6, 0.02, 0.01, 2e5, 2e5, 10e-9, 0.6, 1.0, 0.0, 0.0),
    ("jitter, V0, rotation", 2e6, 0.3, 0.03, 1e3, 5e4, 2e-9, 0.03, 0.9, 0.1, 300e-12),
]
N_CLICK_RUNS = 120
ALPHA = 1e-3


def _click_runs(rng, pt, st, n_runs):
    _, r, ea, eb, na, nb, tau, t_acq, v0, rot, jit = pt

    def link(t):  # geometry moves: light time of B grows linearly through the "pass"
        return clicks.LinkState(ea, eb, 0.0, 2e-3 + 2e-5 * t, 0.0, 2e-5)

    tabs = [coincidence.window_coincidences(rng, w, st, tau).table
            for w in streams.stream_windows(rng, link, t_acq, st, r, na, nb, n_windows=n_runs,
                                           jitter_a_s=jit, jitter_b_s=jit, visibility=v0,
                                           rotation_rad=rot)]
    return np.array(tabs)


def test_click_level_equivalent_to_count_level():
    """Click level + coincidence finder and count level agree in distribution.

    At each of 5 points (visibility from ~0.99 down to ~0.3; multi-pair,
    noise-dominated, jitter/V0/rotation) we compare per-run S and per-run
    QBER of 120 click-level runs with 2000 count-level runs (``physical``
    model): Welch's t-test for the means of S and QBER, and the
    Brown-Forsythe test (Levene, median-centred) for the spread of S.
    15 tests at family level alpha = 0.001, Bonferroni: each p > 0.001/15.
    """
    st = Settings.qkd()
    rng = np.random.default_rng(2024)
    n_tests = 3 * len(EQUIV_POINTS)
    vis = []
    for pt in EQUIV_POINTS:
        name, r, ea, eb, na, nb, tau, t_acq, v0, rot, jit = pt
        tc = _click_runs(rng, pt, st, N_CLICK_RUNS)
        tn = tables.sample_tables(rng, ea, eb, na, nb, t_acq, 2000, st, source_rate_hz=r,
                                  coincidence_window_s=tau, visibility=v0, rotation_rad=rot,
                                  jitter_a_s=jit, jitter_b_s=jit)
        sc, dc = bell.chsh(tc, st)
        sn, dn = bell.chsh(tn, st)
        qc, _, _ = bell.qber(tc, st)
        qn, _, _ = bell.qber(tn, st)
        assert dc.all() and dn.all() and np.isfinite(qc).all() and np.isfinite(qn).all(), name
        p_mean = stats.ttest_ind(sc, sn, equal_var=False).pvalue
        p_var = stats.levene(sc, sn, center="median").pvalue
        p_q = stats.ttest_ind(qc, qn, equal_var=False).pvalue
        for p, what in ((p_mean, "S_mean"), (p_var, "sigma_S"), (p_q, "QBER")):
            assert p > ALPHA / n_tests, f"{name}: {what} differs (p = {p:.2e})"
        # and the coincidence counts themselves agree (Welch on per-run totals)
        p_n = stats.ttest_ind(tc.sum(axis=(1, 2, 3, 4)), tn.sum(axis=(1, 2, 3, 4)),
                              equal_var=False).pvalue
        assert p_n > ALPHA / n_tests, f"{name}: coincidence counts differ (p = {p_n:.2e})"
        link_rates = rates.coincidence_rates(ea, eb, na, nb, r, tau, jitter_a_s=jit, jitter_b_s=jit)
        vis.append(float(rates.expected_visibility(link_rates, v0)))
    assert max(vis) > 0.95 and min(vis) < 0.4


# ---------------------------------------------------------------- scenarios (§5)

def test_swap_scales_with_p_sw():
    rng = np.random.default_rng(9)
    st = Settings.chsh()
    s_means = []
    for swap_probability in (1.0, 0.9, 0.75, 0.5):
        b = scenarios.swap(600e3, np.radians(20.0), 800e3, np.radians(40.0), swap_probability)
        mu_a, mu_b, v = rates.swap_pair_law(b, 1e-3)
        tab = tables.sample_budget_tables(rng, b, 1e-3, 3000, st)
        bt = bell.bell_test(tab, st)
        assert bt.n_undefined == 0
        assert abs(bt.s_mean - SQRT8 * v) < 5 * bt.s_sigma / np.sqrt(3000)
        # coincidences per run: min of the two downlinks' heralded pairs
        assert bt.coincidences_per_run <= min(mu_a, mu_b) * 1.01
        s_means.append(bt.s_mean)
    ratio = np.array(s_means) / s_means[0]
    assert ratio == pytest.approx([1.0, 0.9, 0.75, 0.5], abs=0.02)


def test_qcs_time_bin():
    # t_bin = N_min v / (R eta c) = 30 * 7000 / (1e7 * 1e-3 * 299792458) = 7.0048e-8 s
    assert scenarios.qcs_time_bin_s(7000.0, 1e-3, 30, 1e7) == pytest.approx(7.00485e-8, rel=1e-5)
    t = scenarios.qcs_time_bin_s(np.array([-7000.0, 0.0, 100.0]), np.array([1e-3, 1e-3, 0.0]))
    assert t[0] == pytest.approx(7.00485e-8, rel=1e-5) and t[1] == 0.0 and np.isinf(t[2])
    assert scenarios.qcs_precision_mask(t, 1e-9).tolist() == [False, True, False]


def test_scenarios_vectorised_over_grid():
    rng = np.random.default_rng(4)
    range_m = rng.uniform(500e3, 2500e3, (18, 36))
    zen = rng.uniform(0, np.pi, (18, 36))
    b = scenarios.single_downlink(range_m, zen)
    assert b.eta_b.shape == (18, 36) and (b.eta_b[zen >= np.pi / 2] == 0).all()
    tab = tables.sample_budget_tables(rng, b, 1e-3, 30)
    assert tab.shape == (18, 36, 30, 2, 2, 2, 2)
    # geometry moving between runs: trailing runs axis
    eta = np.linspace(0.01, 0.05, 30)[None, :] * np.ones((4, 1))
    tab = tables.sample_tables(rng, 0.5, eta, 100.0, 1e3, 1e-3, 30, per_run=True)
    assert tab.shape == (4, 30, 2, 2, 2, 2)
    per_run = tab.sum(axis=(0, 2, 3, 4, 5))
    assert per_run[-5:].sum() > 3 * per_run[:5].sum()
    with pytest.raises(ValueError, match="per_run"):
        tables.sample_tables(rng, 0.5, np.ones((4, 7)) * 0.01, 0, 0, 1e-3, 30, per_run=True)


# ---------------------------------------------------------------- reproducibility, bad input

def test_same_seed_same_numbers():
    st = Settings.qkd()
    a = tables.sample_tables(np.random.default_rng(3), 0.5, [0.01, 0.02], 100, 1e3, 1e-3, 30, st)
    b = tables.sample_tables(np.random.default_rng(3), 0.5, [0.01, 0.02], 100, 1e3, 1e-3, 30, st)
    c = tables.sample_tables(np.random.default_rng(4), 0.5, [0.01, 0.02], 100, 1e3, 1e-3, 30, st)
    assert np.array_equal(a, b) and not np.array_equal(a, c)

    def run(seed):
        rng = np.random.default_rng(seed)
        w = clicks.simulate_window(rng, 0.5, 0.05, 1e-3, st, 1e7, 100, 1e3, jitter_b_s=50e-12)
        return w, coincidence.window_coincidences(rng, w, st).table

    (w1, t1), (w2, t2), (_, t3) = run(8), run(8), run(9)
    assert np.array_equal(t1, t2) and not np.array_equal(t1, t3)
    assert all(np.array_equal(x, y) for x, y in zip(w1.b, w2.b))
    assert w1.a.times_ps.dtype == np.int64 and w1.a.outcome.dtype == np.int8
    assert (np.diff(w1.b.times_ps) >= 0).all()


def test_bad_input_raises_named_value_error():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="noise_a_hz"):
        tables.sample_tables(rng, 0.5, 0.1, -1.0, 0.0, 1e-3, 10)
    with pytest.raises(ValueError, match="eta_b"):
        tables.sample_tables(rng, 0.5, np.nan, 0.0, 0.0, 1e-3, 10)
    with pytest.raises(ValueError, match="eta_a"):
        tables.sample_tables(rng, 1.5, 0.1, 0.0, 0.0, 1e-3, 10)
    with pytest.raises(ValueError, match="n_runs"):
        tables.sample_tables(rng, 0.5, 0.1, 0.0, 0.0, 1e-3, 0)
    with pytest.raises(ValueError, match="rng"):
        tables.sample_tables(np.random, 0.5, 0.1, 0.0, 0.0, 1e-3, 10)
    with pytest.raises(ValueError, match="range_m"):
        channel.eta_fs(np.array([1e5, np.nan]), 0.1, 0.6)
    with pytest.raises(ValueError, match="zenith_rad"):
        channel.eta_atm(np.nan)
    with pytest.raises(ValueError, match="source_rate_hz"):
        clicks.simulate_window(rng, 0.5, 0.1, 1e-3, source_rate_hz=-5.0)
    t = np.array([0, 10, 20], dtype=np.int64)
    s = np.zeros(3, dtype=np.uint8)
    o = np.ones(3, dtype=np.int8)
    with pytest.raises(ValueError, match="times_b_ps"):
        coincidence.find_coincidences(rng, t, s, o, t[::-1].copy(), s, o, 1e-9, 2, 2)
    with pytest.raises(ValueError, match="equal"):
        coincidence.find_coincidences(rng, t, s[:2], o, t, s, o, 1e-9, 2, 2)
    with pytest.raises(ValueError, match="times_a_ps"):
        coincidence.find_coincidences(rng, t.astype(float) * np.nan, s, o, t, s, o, 1e-9, 2, 2)
    with pytest.raises(ValueError, match="setting_b"):
        coincidence.find_coincidences(rng, t, s, o, t, s + 5, o, 1e-9, 2, 2)
    with pytest.raises(ValueError, match="probs_b"):
        Settings(probs_b=(0.7, 0.7))
    with pytest.raises(ValueError, match="tables"):
        bell.chsh(np.zeros((3, 2, 2)), Settings.chsh())
    with pytest.raises(ValueError, match="swap_probability"):
        scenarios.swap(5e5, 0.0, 5e5, 0.0, 1.2)


def test_coincidence_finder_rules():
    """Window edges, one-to-one pairing, multi-click merging, offset removal."""
    rng = np.random.default_rng(0)
    tau = 1e-9  # 1000 ps: coincidence if |dt| <= 500 ps
    ta = np.array([0, 10_000, 20_000, 20_300, 40_000], dtype=np.int64)
    sa = np.array([0, 1, 0, 1, 1], dtype=np.uint8)
    oa = np.array([1, -1, 1, 1, -1], dtype=np.int8)
    tb = np.array([500, 10_501, 20_100, 39_600, 39_700], dtype=np.int64) + 7_000_000
    sb = np.array([1, 0, 1, 0, 1], dtype=np.uint8)
    ob = np.array([-1, 1, 1, 1, 1], dtype=np.int8)
    c = coincidence.find_coincidences(rng, ta, sa, oa, tb, sb, ob, tau, 2, 2, offset_b_ps=7_000_000)
    # 0<->500 (edge, counts); 10000<->10501 (501 ps, no); 20000/20300 merge -> one click at
    # 20000 with setting 0 and a random outcome, pairs with 20100; 39600/39700 merge -> 39600
    # (400 ps from 40000: counts)
    assert c.table.sum() == 3
    assert c.table[0, 1, 0, 1] == 1
    assert c.table[1, 0, 1].sum() == 1
    assert c.table[0, 1].sum() == 2
    assert c.singles_a.sum() == 4 and c.singles_b.sum() == 4
    assert len(set(c.index_a.tolist())) == len(c.index_a)


def test_click_window_of_a_link_near_the_horizon():
    """eta_b ~ 1e-20 (a link at the horizon): the window is simulated, A's clicks are all
    unpartnered, and no coincidence is found.  Run in a child process with a time bound, so a
    regression that loops (geometric gaps overflowing at tiny probabilities) fails, not hangs."""
    code = (
        "import numpy as np\n"
        "from bellshadow_ros.core.physics import clicks, coincidence\n"
        "from bellshadow_ros.core.physics.bell import Settings\n"
        "st = Settings.chsh()\n"
        "rng = np.random.default_rng(3)\n"
        "for eta_b in (1e-20, 1e-300, 0.0):\n"
        "    w = clicks.simulate_window(rng, 0.5, eta_b, 10e-3, st, 1e7)\n"
        "    c = coincidence.window_coincidences(rng, w, st, 1e-9)\n"
        "    assert w.b.times_ps.size == 0 and int(c.table.sum()) == 0\n"
        "    assert 4.8e4 < w.a.times_ps.size < 5.2e4\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=REPO)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_click_settings_and_outcomes_with_a_32_bit_generator():
    """Settings and noise outcomes come from raw random bits; with MT19937 (32 random bits per
    raw word) they stay uniform: each setting and outcome near 1/2 within 5 sigma."""
    rng = np.random.Generator(np.random.MT19937(5))
    st = Settings.chsh()
    w = clicks.simulate_window(rng, 0.5, 1e-3, 20e-3, st, 1e7, noise_a_hz=1e5)
    for arr in (w.a.setting, (w.a.outcome > 0)):
        n = arr.size
        assert n > 5e4
        assert abs(arr.mean() - 0.5) < 5 * 0.5 / np.sqrt(n), arr.mean()


def test_coincidence_finder_near_the_int64_limits_and_on_copied_windows():
    """Tags within 2**62 of the int64 limits take the finder's clipped search and pair as
    elsewhere; a window copied (or received) loses the simulator's trusted arrays and is
    checked again, with the same table."""
    rng = np.random.default_rng(8)
    st = Settings.chsh()
    t_a = np.array([10, 2000, 5000, 9000], dtype=np.int64)
    t_b = np.array([11, 2600, 4999, 20000], dtype=np.int64)
    s = np.zeros(4, dtype=np.uint8)
    o = np.ones(4, dtype=np.int8)
    base = coincidence.find_coincidences(rng, t_a, s, o, t_b, s, o, 1e-9, 2, 2)
    assert int(base.table.sum()) == 2  # 10~11 and 5000~4999 within 0.5 ns
    for shift in (2**63 - 30000, -2**63 + 10):
        c = coincidence.find_coincidences(rng, t_a + shift, s, o, t_b + shift, s, o, 1e-9, 2, 2)
        np.testing.assert_array_equal(c.table, base.table)
    w = clicks.simulate_window(rng, 0.5, 0.05, 5e-3, st, 1e7, noise_b_hz=1e3)
    a = coincidence.window_coincidences(np.random.default_rng(1), w, st)
    copied = w._replace(a=clicks.EndClicks(*(np.array(x) for x in w.a)),
                        b=clicks.EndClicks(*(np.array(x) for x in w.b)))
    b = coincidence.window_coincidences(np.random.default_rng(1), copied, st)
    np.testing.assert_array_equal(a.table, b.table)
    bad = copied._replace(a=copied.a._replace(setting=np.full(copied.a.setting.size, 7, np.uint8)))
    with pytest.raises(ValueError):
        coincidence.window_coincidences(np.random.default_rng(1), bad, st)


def _same_clicks(w, v):
    for e, f in ((w.a, v.a), (w.b, v.b)):
        for x, y in zip(e, f):
            assert x.dtype == y.dtype and np.array_equal(x, y)
    assert (w.t_start_s, w.t_acq_s, w.link) == (v.t_start_s, v.t_acq_s, v.link)


@pytest.mark.parametrize("settings", [Settings.chsh(), Settings.qkd()])
def test_batched_windows_equal_window_by_window(settings, monkeypatch):
    """clicks.simulate_windows and coincidence.windows_coincidences give, window by window,
    exactly simulate_window and window_coincidences with each window's own generator: the
    same clicks, tables, singles and indices, and the same draws (the generators end in the
    same state) -- with noise, moving light times, multi-clicks, empty windows, and the rare
    Bernoulli gaps that end before the last trial (forced here by a short first draw)."""
    links = [clicks.LinkState(0.5, 0.04, 0.0, 3.3e-3, 0.0, 1.5e-5),
             clicks.LinkState(0.3, 0.2, 1e-3, 2e-3, -2e-5, 1e-5, 1e5, 1e4),
             clicks.LinkState(0.0, 0.1), clicks.LinkState(1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
             clicks.LinkState(0.9, 0.9, noise_a_hz=0.0, noise_b_hz=0.0, visibility=0.7),
             clicks.LinkState(0.0, 0.0, noise_a_hz=0.0, noise_b_hz=0.0)] * 2
    starts = [2.5 + 1e-3 * k for k in range(len(links))]

    def check(rate, tau):
        gens = [np.random.default_rng([4, k]) for k in range(len(links))]
        ws = clicks.simulate_windows(gens, links, 1e-3, settings, rate, 100.0, 1100.0, starts,
                                     visibility=0.95, rotation_rad=0.02)
        cs = coincidence.windows_coincidences(gens, ws, settings, tau)
        for k, (w, c) in enumerate(zip(ws, cs)):
            g = np.random.default_rng([4, k])
            lk = links[k]
            v = clicks.simulate_window(
                g, lk.eta_a, lk.eta_b, 1e-3, settings, rate,
                100.0 if lk.noise_a_hz is None else lk.noise_a_hz,
                1100.0 if lk.noise_b_hz is None else lk.noise_b_hz, starts[k], lk.light_time_a_s,
                lk.light_time_b_s, lk.light_time_rate_a, lk.light_time_rate_b,
                visibility=0.95 if lk.visibility is None else lk.visibility, rotation_rad=0.02)
            _same_clicks(w, v)
            d = coincidence.window_coincidences(g, v, settings, tau)
            for f in d._fields:
                x, y = getattr(c, f), getattr(d, f)
                assert x.dtype == y.dtype and np.array_equal(x, y), f
            assert g.random() == gens[k].random()

    for rate, tau in ((1e7, 1e-9), (1e8, 3e-9), (0.0, 1e-9)):
        check(rate, tau)
    assert clicks.simulate_windows([], [], 1e-3) == []
    empty = [clicks.LinkState(0.0, 0.0, noise_a_hz=0.0, noise_b_hz=0.0)] * 3
    gens = [np.random.default_rng(k) for k in range(3)]
    ws = clicks.simulate_windows(gens, empty, 1e-3, settings)
    assert all(w.a.times_ps.size == w.b.times_ps.size == 0 for w in ws)
    assert all(c.table.sum() == 0 for c in coincidence.windows_coincidences(gens, ws, settings))
    # a first draw of 16 gaps only: most windows draw on, in both paths alike
    import math
    import types
    monkeypatch.setattr(click_draws, "math", types.SimpleNamespace(
        sqrt=lambda x: -x / 6.0, log1p=math.log1p, isfinite=math.isfinite))
    check(1e7, 1e-9)


def test_bell_tests_stacked_give_each_test_bit_for_bit():
    """bell_test of tables stacked on a first axis (bell_test's batched data plane tests a
    LinkCountsBatch's tests at once) and test_at give exactly each test alone."""
    import dataclasses

    from bellshadow_ros.core.physics.bell import Settings, bell_test, test_at
    rng = np.random.default_rng(11)
    for settings in (Settings(), Settings(angles_a_deg=(0.0, 45.0, 22.5),
                                          angles_b_deg=(-22.5, 22.5, 22.5),
                                          key_a=(2,), key_b=(2,))):
        na, nb = len(settings.angles_a_deg), len(settings.angles_b_deg)
        means = rng.choice([0.0, 0.3, 4.0, 60.0], size=(40, 1, 1, 1, 1, 1))
        tables = rng.poisson(np.broadcast_to(means, (40, 30, na, nb, 2, 2)))
        stacked = bell_test(tables, settings, 1.0, 1e-3)
        for i in range(len(tables)):
            one, got = bell_test(tables[i], settings, 1.0, 1e-3), test_at(stacked, i)
            for f in dataclasses.fields(one):
                np.testing.assert_array_equal(getattr(got, f.name), getattr(one, f.name),
                                              err_msg=f"{f.name} of test {i}")
