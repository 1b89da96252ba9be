"""Whole-Earth shadow engine: grids, visibility, scenarios, the trends of docs/physics.md §8.

Every Monte Carlo here has a fixed seed.  One satellite of a polar 500 km ring at its epoch
(sub-satellite point near 0 N, 91 E) on a 1 deg grid (about 2000 visible cells) unless said.
"""

from dataclasses import replace

import numpy as np
import pytest

from bellshadow_ros.core import shadow as sh
from bellshadow_ros.core.earth.geometry import enu_basis, geodetic_to_ecef, ground_links
from bellshadow_ros.core.earth.grid import AUTHALIC_RADIUS_M, make_grid, neighbours
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale
from bellshadow_ros.core.earth.stations import GroundStation
from bellshadow_ros.core.earth.visibility import hop_counts, space_link_graph, visible_cells
from bellshadow_ros.core.physics.scenarios import SUBSATELLITE
from bellshadow_ros.core.shadow import GroundEnd, ShadowParams, compute_shadow

GRID = make_grid(1.0)


@pytest.fixture(scope="module")
def sat():
    c = Constellation(polar_ring(1, 500e3, "2026-06-21T00:00:00Z"))
    st = c.at(timescale().utc(2026, 6, 21, 0, 0))
    return st.position_ecef_m[0], st.velocity_ecef_mps[0], \
        float(np.degrees(st.latitude_rad[0])), float(np.degrees(st.longitude_rad[0]))


def shadow(sat, scenario="single_downlink", reference=SUBSATELLITE, seed=5, grid=GRID, **kw):
    p = ShadowParams().with_(**kw)
    return compute_shadow(np.random.default_rng(seed), scenario, "sat", sat[0], sat[1], 0, grid,
                          p, reference)


def frac(sat, scenario="single_downlink", **kw):
    return shadow(sat, scenario, **kw).fraction


# ------------------------------------------------------------------ grid and visibility

@pytest.mark.parametrize("kind", ["latlon", "equal_area"])
def test_grid_covers_the_earth(kind):
    g = make_grid(2.0, kind)
    assert g.total_area_m2 == pytest.approx(4 * np.pi * AUTHALIC_RADIUS_M ** 2, rel=1e-9)
    if kind == "equal_area":
        assert g.area_m2.max() / g.area_m2.min() < 1.1
    nb = neighbours(g, np.arange(len(g)))
    assert (nb[:, :2] >= 0).all()            # east/west always exist (longitude wraps)
    assert (nb[g.band == 0, 2] == -1).all()  # nothing south of the southernmost band


def test_bad_grid_and_inputs_are_refused(sat):
    with pytest.raises(ValueError, match="whole number"):
        make_grid(0.7)
    with pytest.raises(ValueError, match="grid kind"):
        make_grid(1.0, "hex")
    with pytest.raises(ValueError, match="scenario must be one of"):
        shadow(sat, "triple_downlink")
    with pytest.raises(ValueError, match="t_acq_s"):
        ShadowParams(t_acq_s=0.0)
    with pytest.raises(ValueError, match="swap_probability"):
        ShadowParams(swap_probability=1.5)
    with pytest.raises(ValueError, match="non-finite"):
        compute_shadow(np.random.default_rng(0), "single_downlink", "s", [np.nan, 0, 0],
                       [0, 0, 0], 0, GRID)


def test_visible_cells_match_brute_force_elevation(sat):
    """The pre-selection by central angle never drops a visible cell."""
    cells, _ = visible_cells(GRID, sat[0])
    enu = enu_basis(np.radians(GRID.latitude_deg), np.radians(GRID.longitude_deg))
    g = ground_links(sat[0][None, :], sat[1][None, :], GRID.position_m, enu)
    np.testing.assert_array_equal(cells, np.flatnonzero(g.elevation_rad >= 0))


@pytest.mark.parametrize("kind", ["latlon", "equal_area"])
def test_visible_cells_everywhere_match_brute_force_elevation(kind):
    """The pre-selection by latitude band and longitude range drops no cell: over the poles,
    across the antimeridian, from low orbit to geostationary, with and without a mask."""
    grid = make_grid(2.0, kind)
    enu = enu_basis(np.radians(grid.latitude_deg), np.radians(grid.longitude_deg))
    rng = np.random.default_rng(8)
    points = [(lat, lon) for lat in (-90.0, -89.9, -45.0, 0.0, 60.0, 89.95, 90.0)
              for lon in (-180.0, -179.9, 0.0, 179.95)]
    points += [(rng.uniform(-90, 90), rng.uniform(-180, 180)) for _ in range(10)]
    for lat, lon in points:
        for alt_m in (300e3, 2000e3, 35786e3):
            pos = geodetic_to_ecef(np.radians(lat), np.radians(lon), alt_m)
            g = ground_links(pos[None, :], np.zeros((1, 3)), grid.position_m, enu)
            for mask_deg in (0.0, 15.0):
                cells, el = visible_cells(grid, pos, mask_deg)
                want = np.flatnonzero(g.elevation_rad >= np.radians(mask_deg))
                np.testing.assert_array_equal(cells, want, err_msg=f"{lat} {lon} {alt_m}")
                np.testing.assert_allclose(el, g.elevation_rad[want], atol=1e-12)


@pytest.mark.parametrize("scenario", ["single_downlink", "single_uplink", "double_downlink",
                                      "swap", "qber", "qcs_precision", "qcs_secure"])
def test_every_shadow_lies_inside_its_visibility_shadow(sat, scenario):
    s = shadow(sat, scenario, t_acq_s=1e-2)
    visible, _ = visible_cells(GRID, sat[0])
    assert set(s.cells[s.passed]) <= set(visible)
    assert s.shadow_area_m2 <= s.visibility_area_m2
    assert s.shadow_area_m2 > 0, scenario
    assert 0 < s.fraction <= 1
    if scenario == "qber":
        assert (s.qber[s.passed] < 0.11).all()


def test_same_seed_same_shadow(sat):
    a, b = shadow(sat, seed=3), shadow(sat, seed=3)
    np.testing.assert_array_equal(a.passed, b.passed)
    np.testing.assert_array_equal(a.s_mean, b.s_mean)
    assert (a.passed != shadow(sat, seed=4).passed).any()  # the edge is finite statistics


@pytest.mark.parametrize("scenario", ["single_downlink", "double_downlink"])
def test_worker_processes_do_not_change_the_shadow(sat, scenario):
    """Pairs are evaluated in tasks with generators spawned from the caller's: the same shadow
    in this process and in two worker processes, and a different task size is a different
    (equally valid) draw of the same shadow."""
    one = shadow(sat, scenario, pairs_per_task=300)
    two = shadow(sat, scenario, pairs_per_task=300, workers=2)
    assert one.cells.size > 4 * 300
    for field in ("passed", "s_mean", "s_sigma", "n_undefined", "coincidences_per_run"):
        np.testing.assert_array_equal(getattr(one, field), getattr(two, field), err_msg=field)
    other = shadow(sat, scenario, pairs_per_task=1000)
    assert other.fraction == pytest.approx(one.fraction, abs=0.02)
    assert not np.array_equal(other.s_mean, one.s_mean, equal_nan=True)
    with pytest.raises(ValueError, match="workers"):
        ShadowParams(workers=0)


def test_small_chunks_give_a_shadow_of_the_same_size_and_skipped_cells_cannot_pass(sat):
    """Small chunks give a valid shadow of the same size; cells skipped by the prescreen have
    a vanishing pass bound and sampling them anyway never passes."""
    small = shadow(sat, max_elements=2000)
    big = shadow(sat)
    assert small.fraction == pytest.approx(big.fraction, abs=0.02)
    assert (~big.sampled).any() and not big.passed[~big.sampled].any()
    everything = shadow(sat, skip_below_probability=0.0)
    assert everything.sampled.all()
    assert not everything.passed[~big.sampled].any()


# ------------------------------------------------------------------ trends (docs/physics.md §8)

def test_shadow_grows_with_t_acq(sat):
    f = [frac(sat, t_acq_s=t, accidental_model="paper") for t in (1e-4, 1e-3, 1e-2)]
    assert f[0] < f[1] < f[2]
    assert f[2] > 1.5 * f[1]


def test_shadow_shrinks_with_background_paper_model(sat):
    f = [frac(sat, background_rate_hz=b, accidental_model="paper") for b in (1e3, 1e4, 1e5)]
    assert f[0] > f[1] > f[2] and f[2] < 0.5 * f[0]


def test_shadow_shrinks_with_dark_counts_paper_model(sat):
    f = [frac(sat, dark_count_rate_hz=d, sat_dark_count_rate_hz=d, accidental_model="paper")
         for d in (1e2, 1e4)]
    assert f[0] > 1.15 * f[1]


def test_physical_model_background_matters_little(sat):
    """Contract §3: with multi-pair accidentals the background hardly moves the shadow."""
    f = [frac(sat, background_rate_hz=b, accidental_model="physical") for b in (1e3, 1e5)]
    assert f[1] == pytest.approx(f[0], abs=0.03)


@pytest.mark.parametrize("model", ["paper", "physical"])
def test_shadow_shrinks_with_n_sigma(sat, model):
    f = [frac(sat, n_sigma=n, accidental_model=model) for n in (1.0, 2.0, 3.0)]
    assert f[0] > f[1] > f[2] > 0


@pytest.mark.parametrize("air_mass,lo", [("secz", 0.55), ("kasten_young", 0.55)])
def test_no_noise_ample_statistics_fills_all_but_the_horizon(sat, air_mass, lo):
    """No noise, 1 s runs: every cell above 10 deg elevation passes; the cells lost are near
    the horizon, where the air mass kills the link (fraction about 0.62 secz, 0.65 K-Y)."""
    p = ShadowParams(t_acq_s=1.0, ground=GroundEnd(background_rate_hz=0.0, dark_count_rate_hz=0.0),
                     sat_dark_count_rate_hz=0.0)
    p = replace(p, hardware=replace(p.hardware, air_mass=air_mass))
    s = compute_shadow(np.random.default_rng(1), "single_downlink", "s", sat[0], sat[1], 0,
                       GRID, p)
    _, el = visible_cells(GRID, sat[0])
    el_deg = np.degrees(el)
    assert s.passed[el_deg >= 10.0].all()
    assert not s.passed[el_deg < 2.0].any()
    assert lo < s.fraction < 0.9


def test_double_downlink_is_symmetric_only_about_the_subsatellite_point(sat):
    s = shadow(sat, "double_downlink", t_acq_s=1e-2)
    lat, lon = s.centroid_deg()
    assert abs(lat - sat[2]) < 1.0 and abs(lon - sat[3]) < 1.0
    off = GroundStation("off", sat[2] + 6.0, sat[3])
    s = shadow(sat, "double_downlink", off, t_acq_s=1e-2)
    lat_s = s.latitude_deg[s.passed]
    assert lat_s.size > 20
    north, south = (lat_s > off.latitude_deg).sum(), (lat_s < off.latitude_deg).sum()
    assert south > 3 * max(north, 1)  # pulled towards the satellite, not centred on the station
    assert s.centroid_deg()[0] < off.latitude_deg - 3.0


def test_asymmetric_noise_the_larger_rate_sets_the_size(sat):
    """Double downlink, paper model, 10 ms, reference under the satellite: (100 Hz at the
    reference, 10 kHz at the other station) is close to (10 kHz, 10 kHz), not (1 kHz, 1 kHz);
    (10 kHz at the reference, 100 Hz elsewhere) is close to (100 Hz, 100 Hz)."""
    def area(ref_bkg, cell_bkg):
        ref = GroundStation("ref", sat[2], sat[3], background_rate_hz=ref_bkg)
        return shadow(sat, "double_downlink", ref, background_rate_hz=cell_bkg, t_acq_s=1e-2,
                      accidental_model="paper").shadow_area_m2
    asym, high, mid = area(100.0, 1e4), area(1e4, 1e4), area(1e3, 1e3)
    assert abs(asym - high) < abs(asym - mid)
    assert high < 0.85 * mid
    # the other placement: the noisy reference under the satellite hardly matters
    other, low = area(1e4, 100.0), area(100.0, 100.0)
    assert abs(other - low) < abs(other - high)


def test_swap_shrinks_with_p_sw_and_vanishes_below_threshold(sat):
    """1 kHz background, 100 Hz dark counts, 10 ms: larger than the double downlink at 0.9,
    smaller at 0.75, all but gone at 0.72 (a few cells in 10^4 by fluctuation), gone at 0.71."""
    kw = dict(background_rate_hz=1e3, dark_count_rate_hz=100.0, sat_dark_count_rate_hz=100.0,
              t_acq_s=1e-2, accidental_model="paper")
    dd = frac(sat, "double_downlink", **kw)
    f = {p: frac(sat, "swap", swap_probability=p, **kw) for p in (0.9, 0.8, 0.75, 0.72, 0.71, 0.7)}
    assert f[0.9] > dd > f[0.75] > 0
    assert f[0.9] > f[0.8] > f[0.75] > f[0.72]
    # S <= 2 sqrt 2 swap_probability: at 0.72 (S <= 2.04) only rare fluctuations pass, below none
    assert f[0.72] < 0.005 and f[0.71] == 0 and f[0.7] == 0


def test_qcs_secure_is_inside_precision_and_uplink_is_smaller(sat):
    prec = shadow(sat, "qcs_precision", t_acq_s=1e-2)
    sec = shadow(sat, "qcs_secure", t_acq_s=1e-2)
    np.testing.assert_array_equal(prec.cells, sec.cells)
    assert not (sec.passed & ~prec.passed).any()
    assert np.isfinite(prec.t_bin_s[prec.passed]).all()
    assert (prec.t_bin_s[prec.passed] <= 1e-9).all()
    assert frac(sat, "single_uplink") < frac(sat, "single_downlink")


def test_the_qcs_secure_shadow_is_drawn_at_1_sigma_whatever_n_sigma(sat):
    """The rule (physics.scenarios.verdict_n_sigma) is applied once, at the entry point
    (ShadowParams.for_scenario): the shadow and its params say 1 sigma; other scenarios keep
    n_sigma."""
    p = ShadowParams(n_sigma=2.5)
    assert p.for_scenario("qcs_secure").n_sigma == 1.0
    assert p.for_scenario("single_downlink") is p
    at_2 = shadow(sat, "qcs_secure", t_acq_s=1e-2, n_sigma=2.5)
    at_1 = shadow(sat, "qcs_secure", t_acq_s=1e-2, n_sigma=1.0)
    assert at_2.params.n_sigma == 1.0
    np.testing.assert_array_equal(at_2.passed, at_1.passed)
    assert shadow(sat, "single_uplink", n_sigma=2.5).params.n_sigma == 2.5


# ------------------------------------------------------------------ constellation

def test_constellation_connectivity_hand_checked():
    """Three satellites on the equator at 0, 30, 60 deg E, 500 km: links 0-1 and 1-2 clear
    the Earth + 100 km (closest approach 6637 km), 0-2 does not (5950 km)."""
    r = 6378137.0 + 500e3
    lons = np.radians([0.0, 30.0, 60.0])
    pos = np.stack([r * np.cos(lons), r * np.sin(lons), np.zeros(3)], axis=-1)
    adj = space_link_graph(pos, 100e3)
    np.testing.assert_array_equal(adj, [[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    hops = hop_counts(adj)
    np.testing.assert_array_equal(hops, [[0, 1, 2], [1, 0, 1], [2, 1, 0]])
    # station A under satellite 0 only; points B under sat 0, 1, 2, under nobody
    a = np.array([True, False, False])
    b = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], bool)
    n_hops, sa, sb = sh.connect(a, b, hops)
    np.testing.assert_array_equal(n_hops, [0, 1, 2, -1])
    np.testing.assert_array_equal(sb, [0, 1, 2, -1])
    # cut the 1-2 link: the third point is no longer connected
    adj2 = adj.copy()
    adj2[1, 2] = adj2[2, 1] = False
    assert sh.connect(a, b, hop_counts(adj2))[0].tolist() == [0, 1, -1, -1]


def test_constellation_shadow_of_three_satellites():
    """The same three satellites: stations under each; the reference under satellite 0.
    Cells under satellite 2 connect over two links (three swaps, p_sw**3); with p_sw = 1
    they pass, with swap_probability = 0.9 (0.73) they cannot: S <= 2 sqrt 2 * 0.73 < 2."""
    r = 6378137.0 + 500e3
    lons = np.radians([0.0, 30.0, 60.0])
    pos = np.stack([r * np.cos(lons), r * np.sin(lons), np.zeros(3)], axis=-1)
    vel = np.stack([np.zeros(3), np.zeros(3), np.full(3, 7600.0)], axis=-1)
    ref = GroundStation("ref", 0.0, 0.0, background_rate_hz=0.0, dark_count_rate_hz=0.0)
    grid = make_grid(2.0)

    def run(swap_probability):
        p = ShadowParams(t_acq_s=1e-2, swap_probability=swap_probability, space_links=True,
                         ground=GroundEnd(background_rate_hz=0.0, dark_count_rate_hz=0.0),
                         sat_dark_count_rate_hz=0.0)
        return sh.constellation_shadow(np.random.default_rng(2), ["s0", "s1", "s2"], pos, vel,
                                       0, grid, p, ref)
    s = run(1.0)
    assert s.extra["reference_in_shadow_of"].tolist() == [True, False, False]
    hops = s.extra["hops"]
    lon = s.longitude_deg
    near = lambda l0: (np.abs(lon - l0) < 2.0) & (np.abs(s.latitude_deg) < 2.0)
    assert (hops[near(0.0)] == 0).all() and (hops[near(60.0)] == 2).all()
    assert s.passed[near(0.0)].all() and s.passed[near(30.0)].all() and s.passed[near(60.0)].all()
    s9 = run(0.9)
    assert s9.passed[near(0.0)].all()                # one swap, 0.9: passes
    assert not s9.passed[hops == 2].any()            # three swaps: 0.729 < 1/sqrt 2
    assert s9.shadow_area_m2 < s.shadow_area_m2


# ------------------------------------------------------------------ station time series

def test_pair_series_over_a_pass():
    """NYC - DC double downlink over the default config's pass (overhead NYC near 450 s)."""
    c = Constellation(polar_ring(1, 500e3, "2026-06-21T00:00:00Z", raan_deg=197.0,
                                 phase_deg=12.2))
    t = timescale().utc(2026, 6, 21, 0, 0, np.arange(0.0, 901.0, 20.0))
    st = c.at(t)
    nyc = GroundStation("nyc", 40.7128, -74.0060)
    dc = GroundStation("dc", 38.9072, -77.0369)
    p = ShadowParams(t_acq_s=1e-2, settings=None)
    res = sh.pair_series(np.random.default_rng(1), "double_downlink", st.position_ecef_m[0],
                         st.velocity_ecef_mps[0], dc, p, station_a=nyc)
    assert res["visible"].any() and not res["visible"].all()
    assert res["passed"].any()
    assert not res["passed"][~res["visible"]].any()
    t_pass = 20.0 * np.flatnonzero(res["passed"])
    assert abs(t_pass.mean() - 450) < 120
    assert (res["margin"][res["passed"]] >= 2).all()
    q = sh.pair_series(np.random.default_rng(1), "qber", st.position_ecef_m[0],
                       st.velocity_ecef_mps[0], dc, p, station_a=nyc)
    assert np.nanmin(q["qber"]) < 0.11


def _intervals(mask, gap=30):
    """Number of passing intervals, merging gaps shorter than ``gap`` samples."""
    idx = np.flatnonzero(mask)
    return 0 if idx.size == 0 else 1 + int((np.diff(idx) > gap).sum())


def test_us_east_pairs_pass_in_two_to_three_peaks_a_day():
    """Contract §8: a polar 500 km satellite (the default config's orbit), double downlink,
    10 ms, 10 kHz background, paper model: S_mean - sigma >= 2 in 2-3 peaks a day for
    NYC-DC, NYC-Boston, DC-Boston, and QBER < 11 % wherever the Bell test passes steadily."""
    c = Constellation(polar_ring(1, 500e3, "2026-06-21T00:00:00Z", raan_deg=197.0,
                                 phase_deg=12.2))
    tt = np.arange(0.0, 86400.0, 10.0)
    st = c.at(timescale().utc(2026, 6, 21, 0, 0, tt))
    pos, vel = st.position_ecef_m[0], st.velocity_ecef_mps[0]
    cities = {"nyc": (40.7128, -74.0060), "dc": (38.9072, -77.0369),
              "boston": (42.3601, -71.0589)}
    p = ShadowParams(t_acq_s=1e-2, accidental_model="paper")
    for a, b in (("nyc", "dc"), ("nyc", "boston"), ("dc", "boston")):
        sa = GroundStation(a, *cities[a], background_rate_hz=1e4)
        sb = GroundStation(b, *cities[b], background_rate_hz=1e4)
        r = sh.pair_series(np.random.default_rng(1), "double_downlink", pos, vel, sb, p,
                           station_a=sa)
        assert 2 <= _intervals(r["passed"]) <= 3, (a, b)
        q = sh.pair_series(np.random.default_rng(2), "qber", pos, vel, sb, p, station_a=sa)
        steady = r["passed"] & np.roll(r["passed"], 1) & np.roll(r["passed"], -1)
        assert steady.sum() >= 10
        assert (q["qber"][steady] < 0.11).mean() > 0.9, (a, b)
