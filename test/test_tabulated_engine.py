"""The tabulated shadow engine draws every cell's verdict with the Monte Carlo engine's law.

For each configuration, one satellite of a polar 500 km ring at its epoch on a 1.5 deg grid:
``SEEDS`` snapshots from each engine (30 runs, the package's shipped pass table). Asserted:

* the mean shadow fractions of the two engines agree within their seed scatter (4 standard
  errors of the difference), and the tabulated engine's expected fraction (sum of area x P)
  lies within 4 standard errors of the Monte Carlo's mean;
* per cell, the pass frequencies of the two engines agree by a two-sample test: every cell's
  Fisher exact test, Bonferroni-corrected over the cells at a family level of 1e-3, and the
  cells pooled in bins of their pass probability, each bin's two-proportion z within 4.
"""

import numpy as np
import pytest
from scipy import stats

from bellshadow_ros.core.earth.geometry import geodetic_to_ecef
from bellshadow_ros.core.earth.grid import make_grid
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale
from bellshadow_ros.core.earth.stations import GroundStation
from bellshadow_ros.core.physics.scenarios import SUBSATELLITE
from bellshadow_ros.core.shadow import ShadowParams, compute_shadow, compute_shadows
from bellshadow_ros.core.shadow.montecarlo import evaluate_pairs
from bellshadow_ros.core.shadow.passlaw import table_for

GRID = make_grid(1.5)
SEEDS = 40


@pytest.fixture(scope="module")
def sat():
    c = Constellation(polar_ring(1, 500e3, "2026-06-21T00:00:00Z"))
    st = c.at(timescale().utc(2026, 6, 21, 0, 0))
    return st.position_ecef_m[0], st.velocity_ecef_mps[0], \
        float(np.degrees(st.latitude_rad[0])), float(np.degrees(st.longitude_rad[0]))


def _noisy_reference(sat):
    return GroundStation("ref", sat[2] + 3.0, sat[3], background_rate_hz=2e5)


#: (name, scenario, ShadowParams.with_ keywords, reference builder or None: sub-satellite)
CONFIGS = [
    ("single downlink", "single_downlink", {}, None),
    ("single downlink, 1 MHz background", "single_downlink", {"background_rate_hz": 1e6}, None),
    ("single downlink, 0.5 ms runs, 10 kHz background", "single_downlink",
     {"t_acq_s": 5e-4, "background_rate_hz": 1e4}, None),
    ("double downlink, symmetric", "double_downlink", {}, None),
    ("double downlink, symmetric 1e5 Hz", "double_downlink", {"background_rate_hz": 1e5}, None),
    ("double downlink, asymmetric noise", "double_downlink", {}, _noisy_reference),
    ("qber", "qber", {}, None),
    ("qber, asymmetric noise, 5 key coincidences", "qber",
     {"qber_min_key_coincidences": 5, "qber_max": 0.08}, _noisy_reference),
    ("single uplink", "single_uplink", {"sat_background_rate_hz": 1e3}, None),
    ("swap", "swap", {"swap_probability": 1.0}, None),
    ("swap, asymmetric noise, 10 ms memory", "swap",
     {"t_acq_s": 1e-2, "background_rate_hz": 1e4}, _noisy_reference),
]


def _snapshots(sat, scenario, kw, ref, engine, seed0):
    p = ShadowParams(key_settings=False).with_(engine=engine, **kw)   # the CHSH settings
    return [compute_shadow(np.random.default_rng(seed0 + k), scenario, "sat", sat[0], sat[1], 0,
                           GRID, p, ref) for k in range(SEEDS)]


@pytest.mark.parametrize("name,scenario,kw,make_ref", CONFIGS, ids=[c[0] for c in CONFIGS])
def test_the_tabulated_engine_has_the_monte_carlo_engines_law(sat, name, scenario, kw, make_ref):
    ref = SUBSATELLITE if make_ref is None else make_ref(sat)
    mc = _snapshots(sat, scenario, kw, ref, "monte_carlo", 1000)
    tab = _snapshots(sat, scenario, kw, ref, "tabulated", 5000)
    assert all(np.array_equal(s.cells, mc[0].cells) for s in mc + tab)
    f_mc = np.array([s.fraction for s in mc])
    f_tab = np.array([s.fraction for s in tab])
    se = np.sqrt(f_mc.var(ddof=1) / SEEDS + f_tab.var(ddof=1) / SEEDS)
    assert 0.02 < f_mc.mean() < 0.98, f"{name}: a degenerate shadow ({f_mc.mean():.3f})"
    assert abs(f_mc.mean() - f_tab.mean()) <= 4 * se + 1e-9, (name, f_mc.mean(), f_tab.mean(), se)
    q = tab[0].pass_probability
    assert q is not None and q.shape == tab[0].cells.shape
    assert np.all((q >= 0) & (q <= 1))
    assert all(np.array_equal(s.pass_probability, q) for s in tab)    # P: no draw
    expected = tab[0].expected_fraction
    assert abs(expected - f_mc.mean()) <= 4 * f_mc.std(ddof=1) / np.sqrt(SEEDS) + 1e-9, \
        (name, expected, f_mc.mean())
    assert mc[0].pass_probability is None and np.isnan(mc[0].expected_shadow_area_m2)

    k_mc = np.sum([s.passed for s in mc], axis=0)
    k_tab = np.sum([s.passed for s in tab], axis=0)
    mixed = np.flatnonzero((k_mc + k_tab > 0) & (k_mc + k_tab < 2 * SEEDS))
    assert mixed.size >= 10, f"{name}: only {mixed.size} cells whose verdict varies"
    p_cells = np.array([stats.fisher_exact([[k_mc[i], SEEDS - k_mc[i]],
                                            [k_tab[i], SEEDS - k_tab[i]]])[1] for i in mixed])
    assert p_cells.min() >= 1e-3 / mixed.size, (name, p_cells.min(), mixed.size)
    edges = np.array([0.0, 0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.98, 1.0 + 1e-12])
    for lo, hi in zip(edges[:-1], edges[1:]):
        b = (q >= lo) & (q < hi)
        n = int(b.sum()) * SEEDS
        if n == 0:
            continue
        a, c = k_mc[b].sum(), k_tab[b].sum()
        pooled = (a + c) / (2 * n)
        if 0 < pooled < 1:
            z = (a - c) / np.sqrt(2 * n * pooled * (1 - pooled))
            assert abs(z) <= 4, (name, lo, hi, a, c, n)


def test_the_constellation_shadow_runs_in_the_tabulated_engine():
    """Its routes are swap tests: tabulated too; connectivity is drawn, so the constellation's
    shadow has no pass probability of its own (each satellite's single shadow has)."""
    c = Constellation(polar_ring(6, 500e3, "2026-06-21T00:00:00Z"))
    st = c.at(timescale().utc(2026, 6, 21, 0, 0))
    p = ShadowParams(engine="tabulated", swap_probability=1.0, space_links=True)
    out = compute_shadows(np.random.default_rng(2), "constellation", list(st.ids),
                          st.position_ecef_m, st.velocity_ecef_mps, 0, GRID, p, SUBSATELLITE)[0]
    assert out.pass_probability is None and 0 < out.fraction < 1
    singles = out.extra["satellite_shadows"]
    assert all(s.pass_probability is not None for s in singles)


def _cell_probability(sat, lat_deg, lon_deg, **kw):
    """Tabulated pass probability of ground points (arrays) seen from ``sat``."""
    p = ShadowParams().with_(engine="tabulated", **kw)
    lat, lon = np.broadcast_arrays(np.asarray(lat_deg, float), np.asarray(lon_deg, float))
    pos = geodetic_to_ecef(np.radians(lat), np.radians(lon), 0.0).reshape(-1, 3)
    n = pos.shape[0]
    res = evaluate_pairs(np.random.default_rng(0), "single_downlink", p,
                         np.broadcast_to(sat[0], (n, 3)).copy(),
                         np.broadcast_to(sat[1], (n, 3)).copy(), pos, lat.ravel(), lon.ravel())
    return res["pass_probability"]


def test_pass_probability_is_zero_outside_the_visibility_shadow(sat):
    # points 25 to 60 deg of arc from the sub-satellite point: below a 500 km satellite's horizon
    lat = sat[2] + np.linspace(25.0, 60.0, 8)
    q = _cell_probability(sat, lat, sat[3], background_rate_hz=1e5)
    assert np.all(q == 0.0)


def test_pass_probability_rises_with_the_acquisition_time(sat):
    lat = sat[2] + np.linspace(0.0, 14.0, 15)
    qs = np.array([_cell_probability(sat, lat, sat[3], t_acq_s=t)
                   for t in (2e-4, 5e-4, 1e-3, 2e-3, 5e-3)])
    assert np.all((qs >= 0) & (qs <= 1))
    assert np.all(np.diff(qs, axis=0) >= -1e-3)          # the table's Monte Carlo noise
    assert np.any(np.diff(qs, axis=0) > 0.1)


def test_pass_probability_rises_with_the_source_rate(sat):
    from dataclasses import replace
    lat = sat[2] + np.linspace(0.0, 14.0, 15)
    qs = []
    for rate_hz in (1e6, 2e6, 5e6, 1e7, 2e7):
        hw = replace(ShadowParams().hardware, source_rate_hz=rate_hz)
        qs.append(_cell_probability(sat, lat, sat[3], hardware=hw))
    qs = np.array(qs)
    assert np.all(np.diff(qs, axis=0) >= -1e-3)
    assert np.any(np.diff(qs, axis=0) > 0.1)


def test_the_shipped_table_is_the_default_tests(tmp_path, monkeypatch):
    # found in the package, not built: an empty cache directory stays empty
    monkeypatch.setenv("BELLSHADOW_CACHE_DIR", str(tmp_path))
    t = table_for(30, 1.0)
    assert (t.n_runs, t.n_sigma) == (30, 1.0) and t.n_tests >= 8000
    assert list(tmp_path.iterdir()) == []


def test_the_engine_is_a_declared_choice():
    with pytest.raises(ValueError, match="^engine: 'exact' is not one of monte_carlo, tabulated"):
        ShadowParams(engine="exact")
    from bellshadow_ros.core.physics.bell import Settings
    with pytest.raises(ValueError, match="four alike CHSH terms"):
        ShadowParams(engine="tabulated", settings=Settings(probs_a=(0.7, 0.3)))


def test_worker_processes_do_not_change_the_tabulated_shadows():
    c = Constellation(polar_ring(4, 500e3, "2026-06-21T00:00:00Z"))
    st = c.at(timescale().utc(2026, 6, 21, 0, 0))
    def run(workers):
        p = ShadowParams(engine="tabulated", workers=workers).with_(background_rate_hz=1e4)
        return compute_shadows([np.random.default_rng(k) for k in range(4)], "double_downlink",
                               list(st.ids), st.position_ecef_m, st.velocity_ecef_mps, 0,
                               GRID, p, SUBSATELLITE)
    one, two = run(1), run(2)
    assert len(one) == len(two) == 4
    for a, b in zip(one, two):
        assert np.array_equal(a.cells, b.cells) and np.array_equal(a.passed, b.passed)
        np.testing.assert_array_equal(a.pass_probability, b.pass_probability)
    assert sum(s.passed.sum() for s in one) > 0


def test_the_asymptotic_engine_is_the_verdict_of_the_expected_counts(sat):
    """S = 4 c (2 sqrt 2 V, less the accidentals), sigma from the expected coincidences, the
    verdict S - n sigma >= 2; no draw (two seeds, one shadow); larger than the finite-statistics
    shadow, which also needs every run of the test defined."""
    p = ShadowParams(engine="asymptotic", n_sigma=1.0)
    a, b = (compute_shadow(np.random.default_rng(k), "single_downlink", "sat", sat[0], sat[1],
                           0, GRID, p, SUBSATELLITE) for k in (1, 2))
    assert np.array_equal(a.passed, b.passed) and a.passed.any()
    ok = np.isfinite(a.s_mean)
    assert np.all(a.s_mean[ok] <= 2 * np.sqrt(2)) and np.all(a.s_mean[ok] > 2.7)
    np.testing.assert_array_equal(a.passed, np.nan_to_num(a.s_mean - a.s_sigma, nan=0) >= 2)
    assert set(np.unique(a.pass_probability)) <= {0.0, 1.0}
    np.testing.assert_array_equal(a.pass_probability, a.passed)
    tab = compute_shadow(np.random.default_rng(1), "single_downlink", "sat", sat[0], sat[1], 0,
                         GRID, ShadowParams(engine="tabulated"), SUBSATELLITE)
    assert a.fraction > tab.expected_fraction
    from bellshadow_ros.nodes.common.shadows import shadow_msg
    assert shadow_msg(a).engine == "asymptotic"
