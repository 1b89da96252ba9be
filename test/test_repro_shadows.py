"""The reproductions of fig:dd_shadow, fig:3x3 and fig:dd_asym_noise (quick variants): files
written, and the paper's qualitative statements checked on the measured numbers."""

import os

import numpy as np
import pytest

from bellshadow_ros import repro


def _run(name, quick_reproduction):
    # the files and numbers of `bellshadow reproduce all --quick` (conftest)
    fig = repro.load_figure(str(quick_reproduction), name)
    for ext in ("png", "json"):
        assert os.path.exists(quick_reproduction / f"{fig.name}.{ext}"), ext
    assert f"{fig.name}.json" in fig.files and f"{fig.name}.png" in fig.files
    assert fig.statements and all(s.ours for s in fig.statements)
    return fig


def test_dd_shadow(quick_reproduction):
    fig = _run("dd_shadow", quick_reproduction)
    d = fig.data
    paper = [r for r in d["snapshots"] if r["accidental_model"] == "paper"]
    assert len(paper) == 3
    # NYC's visibility period of the default pass (0 deg mask) and the overhead instant
    assert 600 < d["visibility_period_s"] < 800
    assert abs(d["t_overhead_s"] - 450) < 30
    span = d["shadow_exists_s"][1] - d["shadow_exists_s"][0]
    assert 0 < span < d["visibility_period_s"]
    mid = min(paper, key=lambda r: r["subsatellite_to_nyc_km"])
    ends = (paper[0], paper[-1])
    # symmetric about NYC only when NYC is under the satellite
    assert mid["subsatellite_to_nyc_km"] < 50 and mid["centroid_to_nyc_km"] < 150
    assert mid["nyc_cell_in_shadow"]
    for r in ends:
        assert r["n_shadow_cells"] > 5
        assert r["centroid_to_nyc_km"] > 500
        assert r["centroid_to_subsatellite_km"] < 0.2 * r["centroid_to_nyc_km"]
        assert r["n_cells_satellite_side"] > 3 * max(r["n_cells_far_side"], 1)
        # NYC outside its own shadow near the edge of its pass, while other cells pass
        assert not r["nyc_cell_in_shadow"]
        assert r["fraction"] < mid["fraction"]
    # NYC paired with itself passes only for part of its visibility
    self_t = np.array(d["nyc_self_test"]["paper"]["t_s"])
    self_ok = np.array(d["nyc_self_test"]["paper"]["passed"], bool)
    assert self_ok.any() and not self_ok.all()
    assert self_t[self_ok].max() - self_t[self_ok].min() < d["visibility_period_s"]
    # Boston and DC lie in the overhead shadow
    assert mid["boston_cell_in_shadow"] and mid["dc_cell_in_shadow"]
    assert any(d["city_pair_tests"]["paper_Boston"]["passed"])
    assert any(d["city_pair_tests"]["paper_DC"]["passed"])
    track = next(s for s in fig.statements if s.claim.startswith("The shadow track lasts"))
    assert track.agrees is False


def test_three_by_three(quick_reproduction):
    fig = _run("3x3", quick_reproduction)
    f = fig.data["fractions"]
    for model in ("paper", "physical"):
        t = np.array(f[model]["t_acq_s"])            # 0.5, 1, 5 ms
        n = np.array(f[model]["n_sigma"])            # 5, 3, 1 sigma
        assert (np.diff(t) > 0).all(), model
        assert (np.diff(n) > 0).all(), model
        assert n[0] < 0.05 and t[-1] > 1.5 * t[0]
    b = np.array(f["paper"]["background_rate_hz"])   # 50, 10, 1 kHz
    assert (np.diff(b) > 0).all() and b[0] < 0.7 * b[-1]
    # the physical model barely responds to background
    bp = np.array(f["physical"]["background_rate_hz"])
    assert np.ptp(bp) < 0.03 < np.ptp(b)
    # never equal to the visibility shadow (docs/physics.md §8)
    assert fig.data["max_fraction"] < 0.9
    assert fig.statements[1].agrees is False


def test_asym_noise(quick_reproduction):
    fig = _run("dd_asym_noise", quick_reproduction)
    comp = fig.data["comparisons"]

    def get(model, lo, placement):
        return next(x for x in comp if x["accidental_model"] == model and x["low_hz"] == lo
                    and x["placement"] == placement)

    for lo in (100.0, 1e3):
        x = get("paper", lo, "noisy_cells")
        # the larger rate sets the size, not the geometric mean
        assert abs(x["asym_km2"] - x["sym_high_km2"]) < abs(x["asym_km2"] - x["sym_gm_km2"])
        assert x["asym_km2"] < 0.8 * x["sym_gm_km2"]
        # the noisy reference under the satellite hardly matters: the smaller rate sets it
        y = get("paper", lo, "noisy_ref")
        assert abs(y["asym_km2"] - y["sym_low_km2"]) < abs(y["asym_km2"] - y["sym_high_km2"])
        assert y["asym_km2"] > x["asym_km2"]
    # symmetric shadows shrink with noise in the paper model, hardly in the physical one
    rows = fig.data["configurations"]

    def sym(model):
        return np.array([r["shadow_area_km2"] for r in rows
                         if r["accidental_model"] == model and r["kind"] == "sym"])
    assert (np.diff(sym("paper")) < 0).all() and sym("paper")[-1] < 0.2 * sym("paper")[0]
    assert np.ptp(sym("physical")) < 0.1 * sym("physical").mean()
    assert [s.agrees for s in fig.statements[:2]] == [True, False]


if __name__ == "__main__":
    pytest.main([__file__, "-q"])
