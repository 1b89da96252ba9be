"""The tabulated pass probability of a cell against the Monte Carlo engine's verdicts for the
same cell: the Monte Carlo engine (core/shadow/montecarlo.py) tests thousands of copies of one
cell, and its pass frequency must be the cell's tabulated P(pass), by a two-sample test against
Bernoulli(P) draws."""

import numpy as np
import pytest
from scipy import stats

from bellshadow_ros.core.physics.bell import Settings
from bellshadow_ros.core.physics.scenarios import DOUBLE_DOWNLINK, QBER, SINGLE_DOWNLINK, SWAP
from bellshadow_ros.core.shadow.budget import Ends, budget_runs, scenario_budget
from bellshadow_ros.core.shadow.montecarlo import sample_and_test
from bellshadow_ros.core.shadow.params import GroundEnd, ShadowParams
from bellshadow_ros.core.shadow.passlaw import PassTable
from bellshadow_ros.core.shadow.tabulated import (
    _errors_allowed,
    chsh_pass_probability,
    chsh_term_parameters,
    chsh_terms,
    qber_pass_probability,
)

N_RUNS = 5
COPIES = 4000


@pytest.fixture(scope="module")
def table():
    return PassTable.build(np.random.default_rng(31), N_RUNS, 1.0, n_tests=1500, n_lam=7,
                           nc_step=0.5)


def _cell(scenario, p, cell_km, cell_zen_deg, ref=None):
    shape = (COPIES, 2)
    ends = Ends(np.full(shape, cell_km * 1e3), np.full(shape, np.radians(cell_zen_deg)))
    ref_end = None
    if ref is not None:
        ref_km, ref_zen_deg, ref_end = ref
        ends.ref_range_m = np.full(shape, ref_km * 1e3)
        ends.ref_zenith_rad = np.full(shape, np.radians(ref_zen_deg))
    return ends, ref_end


QUIET = GroundEnd()
NOISY = GroundEnd(background_rate_hz=3e6)
CASES = [
    # single downlink: from sure passes to sure fails as the range grows
    (SINGLE_DOWNLINK, {}, 1200, 70.0, None),
    (SINGLE_DOWNLINK, {}, 1800, 40.0, None),
    (SINGLE_DOWNLINK, {}, 2500, 40.0, None),
    # noise that lowers the correlator (accidentals), not only the counts
    (SINGLE_DOWNLINK, {"background_rate_hz": 1e7}, 800, 30.0, None),
    # double downlink, symmetric and asymmetric noise
    (DOUBLE_DOWNLINK, {}, 700, 30.0, (700, 30.0, QUIET)),
    (DOUBLE_DOWNLINK, {}, 900, 45.0, (800, 30.0, QUIET)),
    (DOUBLE_DOWNLINK, {"background_rate_hz": 3e6}, 500, 20.0, (500, 20.0, NOISY)),
    (DOUBLE_DOWNLINK, {"background_rate_hz": 1e7}, 500, 20.0, (500, 20.0, QUIET)),
]


@pytest.mark.parametrize("scenario,ground,cell_km,zen_deg,ref", CASES)
def test_a_cells_tabulated_pass_probability_is_its_monte_carlo_pass_frequency(
        table, scenario, ground, cell_km, zen_deg, ref):
    p = ShadowParams(n_runs=N_RUNS).with_(**ground)
    ends, ref_end = _cell(scenario, p, cell_km, zen_deg, ref)
    b2 = scenario_budget(scenario, p, ends, ref_end)
    prob = chsh_pass_probability(budget_runs(b2, np.arange(COPIES), N_RUNS), p.bell_settings,
                                 p, table)
    assert np.all((prob >= 0) & (prob <= 1)) and np.ptp(prob) == 0
    mc = sample_and_test(np.random.default_rng(cell_km), scenario, p, ends, ref_end)
    passes = int(mc["passed_test"].sum())
    drawn = int((np.random.default_rng(7).random(COPIES) < prob[0]).sum())
    # two samples of COPIES verdicts: the Monte Carlo engine's and Bernoulli(P) draws
    table2 = [[passes, COPIES - passes], [drawn, COPIES - drawn]]
    if 0 < passes + drawn < 2 * COPIES:
        assert stats.fisher_exact(table2).pvalue > 1e-3, (prob[0], passes / COPIES)
    # and P itself within the coarse table's accuracy of the frequency
    f = passes / COPIES
    assert abs(prob[0] - f) < 0.03 + 4 * np.sqrt(max(f * (1 - f), 1 / COPIES) / COPIES)


def test_the_four_chsh_terms_must_be_alike_and_a_swap_is_not_tabulated():
    assert chsh_terms(Settings.chsh()) == pytest.approx((0.25, 1 / np.sqrt(2)))
    w, _ = chsh_terms(Settings.qkd())
    assert w == pytest.approx(1 / 8)
    with pytest.raises(ValueError, match="four alike CHSH terms"):
        chsh_terms(Settings(probs_a=(0.7, 0.3)))
    p = ShadowParams(n_runs=N_RUNS)
    ends, ref_end = _cell(SWAP, p, 700, 30.0, (700, 30.0, QUIET))
    with pytest.raises(ValueError, match="swap"):
        chsh_term_parameters(scenario_budget(SWAP, p, ends, ref_end), p.bell_settings, p)


def test_a_table_for_other_runs_is_refused(table):
    p = ShadowParams(n_runs=N_RUNS + 1)
    ends, _ = _cell(SINGLE_DOWNLINK, p, 1000, 40.0)
    b = budget_runs(scenario_budget(SINGLE_DOWNLINK, p, ends, None), np.arange(3), N_RUNS + 1)
    with pytest.raises(ValueError, match="n_runs 5"):
        chsh_pass_probability(b, p.bell_settings, p, table)


QBER_CASES = [(700, 30.0, QUIET, 0.11, 1), (700, 30.0, QUIET, 0.11, 25),
              (500, 20.0, NOISY, 0.11, 1), (500, 20.0, NOISY, 0.2, 100)]


@pytest.mark.parametrize("cell_km,zen_deg,ref_end,qber_max,min_key", QBER_CASES)
def test_a_cells_exact_qber_pass_probability_is_its_monte_carlo_pass_frequency(
        cell_km, zen_deg, ref_end, qber_max, min_key):
    p = ShadowParams(n_runs=N_RUNS, qber_max=qber_max, qber_min_key_coincidences=min_key) \
        .with_(background_rate_hz=ref_end.background_rate_hz)
    ends, _ = _cell(QBER, p, cell_km, zen_deg, (cell_km, zen_deg, ref_end))
    b2 = scenario_budget(QBER, p, ends, ref_end)
    prob = qber_pass_probability(budget_runs(b2, np.arange(COPIES), N_RUNS), Settings.qkd(), p)
    mc = sample_and_test(np.random.default_rng(cell_km + min_key), QBER, p, ends, ref_end)
    with np.errstate(invalid="ignore"):         # the QBER verdict of montecarlo.evaluate_pairs
        passed = np.isfinite(mc["qber"]) & (mc["qber"] < qber_max) & (mc["n_key"] >= min_key)
    f = passed.mean()
    assert np.ptp(prob) == 0 and 0.0 <= prob[0] <= 1.0
    assert abs(prob[0] - f) < 4 * np.sqrt(max(f * (1 - f), 1 / COPIES) / COPIES), (prob[0], f)


def test_the_qber_threshold_is_strict_as_the_verdicts_division():
    m = np.arange(1, 2000)
    k = _errors_allowed(m, 0.11)
    assert np.all(k / m < 0.11) and np.all((k + 1) / m >= 0.11)
