"""The time-series reproductions (fig:CHSHstds, fig:CHSHvEbit, fig:NYC_qkd_network) and the
QBER-vs-Bell shadows (fig:QBER_vs_Bell), quick variants: files, and the qualitative
statements asserted on the measured numbers."""

import math
import os

import numpy as np
import pytest

from bellshadow_ros import repro


def _run(name, quick_reproduction):
    # the files and numbers of `bellshadow reproduce all --quick` (conftest)
    fig = repro.load_figure(str(quick_reproduction), name)
    assert os.path.exists(quick_reproduction / f"{name}.png")
    assert os.path.exists(quick_reproduction / f"{name}.json")
    assert fig.statements and all(s.ours for s in fig.statements)
    return fig


@pytest.fixture(scope="module")
def figs(quick_reproduction):
    out = {}
    for name in ("CHSHstds", "CHSHvEbit", "NYC_qkd_network", "QBER_vs_Bell"):
        out[name] = _run(name, quick_reproduction)
    return out


def test_chsh_series(figs):
    fig = figs["CHSHstds"]
    d = fig.data
    assert d["max_elevation_deg"] > 89.0 and abs(d["culmination_s"] - 4900) < 30
    t = np.asarray(d["t_s"])
    el = np.asarray(d["elevation_deg"])
    for model, m in d["models"].items():
        s = np.asarray(m["s_mean"], float)
        sig = np.asarray(m["s_sigma"], float)
        # undefined tests are gaps, never S = 4
        undefined = np.asarray(m["n_undefined"]) != 0
        assert undefined.any() and np.isnan(s[undefined]).all()
        # peak near 2 sqrt2 V at culmination, below 2 sqrt2
        assert abs(m["s_peak"] - m["s_expected_peak"]) < 0.1
        assert 2.6 < m["s_peak"] < 2 * math.sqrt(2) + 0.05
        # sigma grows towards the pass edges
        assert m["sigma_low"] > 2 * m["sigma_high"]
        assert np.nanmedian(sig[el > 60]) < np.nanmedian(sig[(el > 10) & (el < 30)])
        # the 1-sigma interval contains culmination and is nested 1 > 3 > 5 sigma
        lo, hi = m["main_1"]
        assert lo < d["culmination_s"] < hi and 100 < m["main_1_len"] < 500
        assert m["passing_1_s"] > m["passing_3_s"] > m["passing_5_s"] > 0
        p1, p3, p5 = (np.asarray(m[f"passed_{k}sigma"]) for k in ("1", "3", "5"))
        assert not (p5 & ~p3).any() and not (p3 & ~p1).any()
        # passing tests have S - sigma >= 2
        assert (s[p1] - sig[p1] >= 2).all()
        assert not p1[el < 10].any()
    # the paper model's stronger noise accidentals: a shorter passing time
    assert d["models"]["paper"]["passing_1_s"] < d["models"]["physical"]["passing_1_s"]
    assert t.size > 300


def test_chsh_ebit(figs):
    d = figs["CHSHvEbit"].data
    ebit = np.asarray(d["ebit_rate_hz"])
    t = np.asarray(d["t_s"])
    assert abs(t[np.argmax(ebit)] - d["culmination_s"]) <= 2
    assert np.nanmax(d["ebit_rate_norm"]) == pytest.approx(1.0)
    p, q = d["models"]["paper"], d["models"]["physical"]
    # some ebit rate is not enough: ebits flow much longer than the test passes, and at the
    # edge of passing the ebit rate still exceeds the noise rate
    assert p["passing_s"] < 0.6 * p["time_ebit_above_1khz_s"]
    assert p["ebit_at_pass_edges_hz"] > p["noise_b_hz"]
    assert 0.02 < p["ebit_at_pass_edges_rel"] < 0.5
    # the physical model passes at lower ebit rates
    assert q["ebit_min_passing_hz"] < p["ebit_min_passing_hz"]
    passed = np.asarray(p["passed_1sigma"])
    assert ebit[passed].min() > 0.02 * ebit.max()


def test_qkd_network(figs):
    d = figs["NYC_qkd_network"].data
    for key in ("dc", "boston"):
        pr = d["pairs"][key]
        pm = pr["models"]["paper"]
        # two to three passing peaks a day (paper model, as in test_core_shadows)
        assert 2 <= pm["n_peaks_day"] <= 3, key
        assert pm["n_peaks_day"] <= pm["n_windows_day"]
        for model, m in pr["models"].items():
            margin = np.asarray(m["margin"], float)
            passed = np.asarray(m["passed"])
            assert (margin[passed] >= 2).all()
            # QBER < 11 % where the violation is strong and steady
            assert m["n_steady"] >= 5 and m["steady_qber_below_fraction"] > 0.9, (key, model)
        # larger fluctuations, larger QBER
        assert pm["sigma_qber_spearman"] > 0.3
        assert pm["qber_where_failing_median"] > pm["qber_where_passing_median"]
        # S - sigma maximum and QBER minimum coincide within a smoothing window
        for e in pm["peak_extrema"]:
            assert abs(e["t_max_margin_s"] - e["t_min_qber_s"]) <= 60
            assert e["max_margin"] >= 2 and e["min_qber"] < 0.11
    # Boston (closer to NYC) passes at least as often as DC
    dc, bo = d["pairs"]["dc"]["models"]["paper"], d["pairs"]["boston"]["models"]["paper"]
    assert bo["n_peaks_day"] >= dc["n_peaks_day"]
    assert d["inset_windows"]["dc"] is not None and d["inset_windows"]["boston"] is not None


def test_qber_vs_bell(figs):
    fig = figs["QBER_vs_Bell"]
    assert any(f.endswith(".rrd") for f in fig.files)
    rows = fig.data["snapshots"]
    paper = [r for r in rows if r["accidental_model"] == "paper"]
    phys = [r for r in rows if r["accidental_model"] == "physical"]
    mid = paper[1]
    # the Bell shadow lies inside the QBER shadow, which is larger; strong overlap
    assert mid["bell_inside_qber"] > 0.9
    assert mid["qber_area_km2"] >= mid["bell_area_km2"] > 0
    assert mid["jaccard"] > 0.5
    assert mid["nyc_in_qber_shadow"] and mid["nyc_in_bell_shadow"]
    assert mid["nyc_elevation_deg"] > 80
    # away from NYC: NYC outside its own shadows, no Bell shadow left
    for r in (paper[0], paper[2]):
        assert not r["nyc_in_qber_shadow"] and r["nyc_elevation_deg"] < 20
        assert r["bell_area_km2"] < 0.1 * mid["bell_area_km2"]
    assert phys[1]["bell_inside_qber"] > 0.9
    assert phys[1]["qber_area_km2"] > phys[1]["bell_area_km2"]
