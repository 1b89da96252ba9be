"""The quick variants of the network reproductions (secure_precision_shadow, q_net_compare,
q_net_compare_constellation): their files, and the qualitative statements checked on the
numbers they plot."""

import os

import pytest

from bellshadow_ros import repro


def run(name, quick_reproduction):
    # the files and numbers of `bellshadow reproduce all --quick` (conftest)
    fig = repro.load_figure(str(quick_reproduction), name)
    for ext in ("png", "json"):
        assert os.path.getsize(quick_reproduction / f"{name}.{ext}") > 0
    assert f"{name}.png" in fig.files and f"{name}.json" in fig.files
    assert fig.quick and fig.paper_label == f"fig:{name}"
    return fig


def test_secure_precision_shadow(quick_reproduction):
    fig = run("secure_precision_shadow", quick_reproduction)
    assert os.path.exists(quick_reproduction / "secure_precision_shadow.rrd")
    rows = fig.data["scan"]
    assert all(r["secure_inside_precision"] for r in rows)
    for t in (1e-3, 1e-2):
        for m in ("paper", "physical"):
            sel = sorted((r for r in rows if r["t_acq_s"] == t and r["accidental_model"] == m),
                         key=lambda r: r["n_min"])
            areas = [r["precision_area_km2"] for r in sel]
            # the precision shadow shrinks with N_min (t_bin grows in proportion)
            assert all(a >= b for a, b in zip(areas, areas[1:])) and areas[0] > 2 * areas[-2]
            # the secure part does not depend on N_min: the precision shadow shrinks into it
            by = {r["n_min"]: r for r in sel}
            assert by[30.0]["secure_over_precision"] > by[1.0]["secure_over_precision"]
            assert by[30.0]["secure_over_precision"] >= 0.8
    ten = {r["n_min"]: r for r in rows if r["t_acq_s"] == 1e-2 and r["accidental_model"] == "paper"}
    one = {r["n_min"]: r for r in rows if r["t_acq_s"] == 1e-3 and r["accidental_model"] == "paper"}
    # at 10 ms the N_min = 30 precision shadow equals its secure part; at 1 ms it is sparse
    assert ten[30.0]["n_precision_not_secure_cells"] == 0
    assert one[1.0]["secure_over_precision"] < 0.7
    # near the sub-satellite point the N_min = 30 shadow is secure even at 1 ms
    assert one[30.0]["secure_over_precision_core"] >= 0.95
    st = fig.statements[0]
    assert "N_min = 30" in st.claim and "Satellite background 0 Hz" in st.ours
    assert st.agrees == (one[30.0]["secure_over_precision"] >= 0.99)
    assert fig.params["sat_background_rate_hz"] == 0.0


def test_q_net_compare(quick_reproduction):
    fig = run("q_net_compare", quick_reproduction)
    rows = fig.data["shadows"]
    for m in ("paper", "physical"):
        dd = next(r["fraction"] for r in rows
                  if r["scenario"] == "double_downlink" and r["accidental_model"] == m)
        sw = {r["swap_probability"]: r for r in rows
              if r["scenario"] == "swap" and r["accidental_model"] == m}
        f = {p: r["fraction"] for p, r in sw.items()}
        assert f[0.9] > dd > f[0.75] > 0                 # larger at 0.9, smaller at 0.75
        assert f[0.72] < 0.005 and f[0.71] == 0 and f[0.70] == 0   # gone at <= 0.72
        ps = sorted(f)
        assert all(f[a] <= f[b] + 0.01 for a, b in zip(ps, ps[1:]))  # grows with p_sw
        assert f[1.0] < 0.6                              # never the whole visibility shadow
    assert [s.agrees for s in fig.statements[:4]] == [True, False, True, True]


def test_q_net_compare_constellation(quick_reproduction):
    fig = run("q_net_compare_constellation", quick_reproduction)
    r = {(x["accidental_model"], x["reading"]): x for x in fig.data["readings"]
         if x["time_s"] == 0}
    for m in ("physical", "paper"):
        conn, swap = r[(m, "connectivity")], r[(m, "swap_test")]
        assert conn["fraction_of_union"] > 5 * swap["fraction_of_union"]
        assert conn["n_shadow_cells"] >= swap["n_shadow_cells"]
        # cities on opposite sides of the Earth connect only in the connectivity reading
        assert conn["max_separation_deg"] > 150 and swap["max_separation_deg"] < 90
        assert conn["area_beyond_90deg_km2"] > 0 and swap["area_beyond_90deg_km2"] == 0
        assert conn["max_hops"] >= 4
        # S <= 2 sqrt 2 * 0.9^3 = 2.06 over two links: at most a stray fluctuation passes
        assert swap["n_shadow_cells_2plus_hops"] <= 0.01 * swap["n_shadow_cells"]
        assert conn["satellites_serving"] == 10 and swap["satellites_serving"] <= 3
    assert 0.15 < r[("physical", "connectivity")]["fraction_of_union"] < 0.3   # ~0.21
    assert r[("physical", "swap_test")]["fraction_of_union"] < 0.05            # ~0.024
    dd = fig.data["double_downlink"]["0_physical"]
    assert dd["cells_in_two_shadows"] == 0 and dd["max_diameter_km"] < 6000
    assert r[("physical", "connectivity")]["shadow_area_km2"] > 3 * max(dd["areas_km2"])
    assert fig.statements[1].agrees is True and "connectivity" in fig.statements[3].why


@pytest.mark.parametrize("name", ["secure_precision_shadow", "q_net_compare",
                                  "q_net_compare_constellation"])
def test_registered(name):
    mod = repro.figure_module(name)
    assert mod.NAME == name and mod.PAPER_LABEL == f"fig:{name}"
