"""Link geometry against hand-computed cases, Skyfield's WGS84, and a real pass."""

import math

import numpy as np
import pytest
from skyfield.api import wgs84

from bellshadow_ros.core.earth.geometry import (
    WGS84_A_M,
    ecef_to_geodetic,
    enu_basis,
    geodetic_to_ecef,
    ground_links,
    line_of_sight_clear,
)
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale
from bellshadow_ros.core.units import SPEED_OF_LIGHT_M_S

A = WGS84_A_M


def test_geodetic_round_trip_against_skyfield():
    lat = np.radians([40.7128, -33.9, 89.9, 0.0, -90.0])
    lon = np.radians([-74.006, 18.4, 10.0, 179.9, 0.0])
    h = np.array([10.0, 500e3, 1200e3, 0.0, 35786e3])
    xyz = geodetic_to_ecef(lat, lon, h)
    for k in range(len(lat)):
        ref = wgs84.latlon(math.degrees(lat[k]), math.degrees(lon[k]), h[k]).itrs_xyz.m
        np.testing.assert_allclose(xyz[k], ref, atol=1e-6)
    lat2, lon2, h2 = ecef_to_geodetic(xyz)
    np.testing.assert_allclose(lat2, lat, atol=1e-11)
    np.testing.assert_allclose(h2, h, atol=1e-4)
    np.testing.assert_allclose(lon2[:-1], lon[:-1], atol=1e-12)  # the pole has no longitude


def test_elevation_azimuth_visibility_hand_computed():
    # Station on the equator at the prime meridian: ECEF (a, 0, 0); there east = +y,
    # north = +z, up = +x.
    station = geodetic_to_ecef(0.0, 0.0, 0.0)
    enu = enu_basis(0.0, 0.0)
    np.testing.assert_allclose(enu, [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-15)
    sats = np.array([
        [A + 500e3, 0.0, 0.0],          # straight up: el 90 deg, range 500 km
        [A + 100e3, 100e3, 0.0],        # up and east equally: el 45 deg, az 90 deg
        [A, 0.0, 300e3],                # due north on the horizon: el 0, az 0
        [A - 100e3, 0.0, 100e3],        # north, below the horizon: el -45 deg
        [A + 300e3, -300e3 * math.sqrt(3), 0.0],   # west, el 30 deg, az 270 deg
    ])
    vel = np.zeros_like(sats)
    g = ground_links(sats, vel, station, enu)
    np.testing.assert_allclose(np.degrees(g.elevation_rad), [90, 45, 0, -45, 30], atol=1e-9)
    np.testing.assert_allclose(np.degrees(g.azimuth_rad[1:]), [90, 0, 0, 270], atol=1e-9)
    np.testing.assert_allclose(g.range_m[:3], [500e3, 100e3 * math.sqrt(2), 300e3], rtol=1e-12)
    np.testing.assert_allclose(g.light_time_s, g.range_m / SPEED_OF_LIGHT_M_S)
    visible = g.elevation_rad >= 0.0
    assert visible.tolist() == [True, True, True, False, True]
    # Moving straight up at 1 km/s: the range grows at 1 km/s; moving sideways: no range rate.
    g2 = ground_links(sats[0], [1000.0, 0, 0], station, enu)
    assert g2.range_rate_mps == pytest.approx(1000.0)
    g3 = ground_links(sats[0], [0, 7000.0, 0], station, enu)
    assert g3.range_rate_mps == pytest.approx(0.0, abs=1e-9)


def test_range_rate_changes_sign_at_closest_approach():
    ring = polar_ring(1, 500e3, "2026-06-21T00:00:00Z")
    c = Constellation(ring)
    ts = timescale()
    seconds = np.arange(0.0, 5700.0, 1.0)
    t = ts.utc(2026, 6, 21, 0, 0, seconds)
    state = c.at(t)
    # A station right under the first ascending pass, 3 deg off the track.
    k0 = 600
    lat, lon = state.latitude_rad[0, k0], state.longitude_rad[0, k0] + np.radians(3.0)
    station = geodetic_to_ecef(lat, lon, 0.0)
    g = ground_links(state.position_ecef_m[0], state.velocity_ecef_mps[0], station,
                     enu_basis(lat, lon))
    pass_ = g.elevation_rad > 0
    i_min = int(np.argmin(np.where(pass_, g.range_m, np.inf)))
    assert pass_[i_min - 60:i_min + 60].all()
    assert (g.range_rate_mps[i_min - 60:i_min - 1] < 0).all()
    assert (g.range_rate_mps[i_min + 2:i_min + 60] > 0).all()
    crossing = np.nonzero(np.diff(np.sign(g.range_rate_mps[i_min - 60:i_min + 60])))[0]
    assert len(crossing) == 1 and abs(crossing[0] + i_min - 60 - i_min) <= 1
    # The range rate is the time derivative of the range.
    np.testing.assert_allclose(np.gradient(g.range_m, seconds)[1:-1], g.range_rate_mps[1:-1],
                               atol=0.5)


def test_space_link_line_of_sight():
    r = A + 500e3
    a = np.array([r, 0.0, 0.0])
    # 36 deg apart in a 500 km ring: the chord's lowest point is r cos 18 deg - a = 163 km up.
    b = r * np.array([math.cos(math.radians(36)), math.sin(math.radians(36)), 0.0])
    assert line_of_sight_clear(a, b, margin_m=100e3)
    # 42 deg apart: the chord dips to r cos 21 deg - a = 43 km, under a 100 km margin.
    c = r * np.array([math.cos(math.radians(42)), math.sin(math.radians(42)), 0.0])
    assert not line_of_sight_clear(a, c, margin_m=100e3)
    assert line_of_sight_clear(a, c, margin_m=0.0)
    # Opposite sides of the Earth: blocked.
    assert not line_of_sight_clear(a, -a, margin_m=0.0)
