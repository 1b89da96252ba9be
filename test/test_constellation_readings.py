"""The constellation shadow's two readings (docs/physics.md §5.5): ``connectivity`` (a cell
passes when it and the reference each pass a single downlink with satellites joined by space
links: the paper's figure) and ``swap_test`` (also an end-to-end swap test with
p_sw^(hops + 1)); and ``space_links`` False (no satellite-satellite links)."""

import os

import numpy as np
import pytest
from conftest import REPO  # noqa: E402

from bellshadow_ros.core import shadow as sh
from bellshadow_ros.core.config import ConfigError, check_value, load_config
from bellshadow_ros.core.earth.grid import make_grid
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale
from bellshadow_ros.core.earth.stations import GroundStation
from bellshadow_ros.core.shadow import GroundEnd, ShadowParams, compute_shadows

QUIET = dict(ground=GroundEnd(background_rate_hz=0.0, dark_count_rate_hz=0.0),
             sat_dark_count_rate_hz=0.0, t_acq_s=1e-2, space_links=True)


def equator_three():
    """Three satellites on the equator at 0, 30, 60 deg E, 500 km (links 0-1 and 1-2 only,
    see test_core_shadows.test_constellation_connectivity_hand_checked); a quiet reference
    under satellite 0."""
    r = 6378137.0 + 500e3
    lons = np.radians([0.0, 30.0, 60.0])
    pos = np.stack([r * np.cos(lons), r * np.sin(lons), np.zeros(3)], axis=-1)
    vel = np.stack([np.zeros(3), np.zeros(3), np.full(3, 7600.0)], axis=-1)
    ref = GroundStation("ref", 0.0, 0.0, background_rate_hz=0.0, dark_count_rate_hz=0.0)
    return pos, vel, ref


def run_three(**kw):
    pos, vel, ref = equator_three()
    p = ShadowParams(**{**QUIET, **kw})
    return sh.constellation_shadow(np.random.default_rng(2), ["s0", "s1", "s2"], pos, vel, 0,
                                   make_grid(2.0), p, ref)


def near(s, lon0):
    return (np.abs(s.longitude_deg - lon0) < 2.0) & (np.abs(s.latitude_deg) < 2.0)


@pytest.fixture(scope="module")
def ring10():
    """The paper's 10-satellite polar ring at 500 km (1 ms, p_sw 0.9, 10 kHz background,
    100 Hz dark counts), both readings from the same generator seed."""
    c = Constellation(polar_ring(10, 500e3, "2026-06-21T00:00:00Z"))
    st = c.at(timescale().utc(2026, 6, 21, 0, 0))
    out = {}
    for reading in sh.params.CONSTELLATION_READINGS:
        p = ShadowParams(t_acq_s=1e-3, swap_probability=0.9, space_links=True,
                         constellation_reading=reading).with_(background_rate_hz=1e4)
        out[reading] = compute_shadows(np.random.default_rng(7), "constellation", list(st.ids),
                                       st.position_ecef_m, st.velocity_ecef_mps, 0,
                                       make_grid(2.0), p)[0]
    return out


def test_default_reading_is_the_swap_test_without_links():
    """The schema's defaults (links.space_links: false, as the ephemeris node's)."""
    p = ShadowParams()
    assert p.constellation_reading == "swap_test" and p.space_links is False


def test_connectivity_contains_the_swap_test_shadow(ring10):
    conn, swap = ring10["connectivity"], ring10["swap_test"]
    np.testing.assert_array_equal(conn.cells, swap.cells)
    # same seed: the same single-downlink shadows, so the same connected cells
    for a, b in zip(conn.extra["satellite_shadows"], swap.extra["satellite_shadows"]):
        np.testing.assert_array_equal(a.passed, b.passed)
    np.testing.assert_array_equal(conn.extra["connected"], swap.extra["connected"])
    assert not (swap.passed & ~conn.passed).any()
    np.testing.assert_array_equal(conn.passed, conn.extra["connected"])
    assert conn.extra["reading"] == "connectivity" and swap.extra["reading"] == "swap_test"
    # a connected cell's S is its own single downlink's: it passes the single-downlink test
    ok = conn.passed
    assert np.isfinite(conn.s_mean[ok]).all()
    assert (conn.s_mean[ok] - conn.params.n_sigma * conn.s_sigma[ok] >= 2.0).all()


def test_ten_satellite_ring_connectivity_is_much_larger_than_the_swap_test(ring10):
    conn, swap = ring10["connectivity"].fraction, ring10["swap_test"].fraction
    assert 0.12 < conn < 0.3          # paper-like patches under the whole ring (~0.2)
    assert swap < 0.05                # only routes of 0 or 1 link can pass at p_sw = 0.9
    assert conn > 5 * swap
    hops = ring10["connectivity"].extra["hops"]
    assert hops[ring10["connectivity"].passed].max() >= 4   # far side of the Earth
    # two or more links: S <= 2 sqrt 2 * 0.729 = 2.06 before noise, a stray cell at most
    swap_hops = hops[ring10["swap_test"].passed]
    assert (swap_hops >= 2).sum() <= 0.01 * swap_hops.size


def test_connectivity_passes_routes_the_swap_test_cannot():
    """p_sw = 0.9: the cells under satellite 2 (two links, 0.729) fail the swap test but
    are connected."""
    swap = run_three(swap_probability=0.9)
    conn = run_three(swap_probability=0.9, constellation_reading="connectivity")
    assert not swap.passed[near(swap, 60.0)].any()
    assert conn.passed[near(conn, 60.0)].all() and conn.passed[near(conn, 30.0)].all()
    assert conn.passed[near(conn, 0.0)].all()


@pytest.mark.parametrize("reading", ["connectivity", "swap_test"])
def test_without_space_links_only_the_reference_satellite_connects(reading):
    """Hand-checked geometry: the reference lies under satellite 0 only; without space links
    only the cells in satellite 0's own shadow connect (0 hops), whatever the reading."""
    with_links = run_three(swap_probability=1.0, constellation_reading=reading)
    s = run_three(swap_probability=1.0, constellation_reading=reading, space_links=False)
    assert s.extra["space_links"] is False and with_links.extra["space_links"] is True
    assert s.extra["reference_in_shadow_of"].tolist() == [True, False, False]
    hops = s.extra["hops"]
    assert set(np.unique(hops).tolist()) <= {-1, 0}
    own = s.extra["satellite_shadows"][0]
    in_own = np.isin(s.cells, own.cells[own.passed])
    np.testing.assert_array_equal(s.extra["connected"], in_own)
    assert s.passed[near(s, 0.0)].all()
    assert not s.passed[near(s, 30.0)].any() and not s.passed[near(s, 60.0)].any()
    # with links the far cells connect; an explicit adjacency does not bring them back
    assert with_links.passed[near(with_links, 60.0)].all()
    pos, vel, ref = equator_three()
    p = ShadowParams(**{**QUIET, "space_links": False}, swap_probability=1.0,
                     constellation_reading=reading)
    forced = sh.constellation_shadow(np.random.default_rng(2), ["s0", "s1", "s2"], pos, vel, 0,
                                     make_grid(2.0), p, ref, adjacency=np.ones((3, 3), bool))
    np.testing.assert_array_equal(forced.passed, s.passed)


def test_a_bad_reading_is_refused_naming_the_field_and_values():
    with pytest.raises(ValueError, match=r"^constellation_reading: 'swap' is not one of "
                                         r"connectivity, swap_test$"):
        ShadowParams(constellation_reading="swap")
    with pytest.raises(ValueError, match="space_links"):
        ShadowParams(space_links="yes")
    with pytest.raises(ConfigError) as err:
        check_value("shadow.constellation_reading", "paper")
    assert str(err.value).startswith("constellation_reading: 'paper' is not one of")
    assert check_value("shadow.constellation_reading", "connectivity") == "connectivity"


def test_from_config_fills_both(tmp_path):
    cfg = load_config(os.path.join(REPO, "config", "default.yaml"))
    p = ShadowParams.from_config(cfg)
    assert p.constellation_reading == "swap_test"
    assert p.space_links is cfg["links"]["space_links"]
    for name in ("shadows.yaml", "walker_100.yaml"):
        assert ShadowParams.from_config(load_config(os.path.join(REPO, "config", name))) \
            .space_links is True
    path = tmp_path / "c.yaml"
    path.write_text("constellation: {synthetic: [{kind: polar_ring, n_satellites: 2}]}\n"
                    "links: {space_links: true}\n"
                    "shadow: {constellation_reading: connectivity}\n")
    p = ShadowParams.from_config(load_config(str(path)))
    assert p.constellation_reading == "connectivity" and p.space_links is True
    path.write_text("shadow: {constellation_reading: both}\n")
    with pytest.raises(ConfigError, match="shadow.constellation_reading: 'both' is not one of"):
        load_config(str(path))
