"""Orbits against independent values: Skyfield called directly, and Kepler's laws."""

import math
import os

import numpy as np
import pytest
from conftest import REPO
from skyfield.api import EarthSatellite, wgs84
from skyfield.framelib import itrs

from bellshadow_ros.core.earth.orbits import (
    MU_WGS72_M3PS2,
    RADIUS_WGS72_M,
    Constellation,
    OrbitError,
    load_tle_file,
    polar_ring,
    timescale,
    walker,
)

ISS_L1 = "1 25544U 98067A   18135.61844383  .00002728  00000-0  48567-4 0  9998"
ISS_L2 = "2 25544  51.6402 181.0633 0004018  88.8954  22.2246 15.54059185113452"


def test_real_tle_matches_skyfield_called_directly():
    sats = load_tle_file(os.path.join(REPO, "config", "sample.tle"))
    assert [s.id for s in sats] == ["iss_zarya", "flock_2e_1"]
    ts = timescale()
    t = ts.utc(2018, 5, 15, 15, np.arange(0, 180, 7.0))  # three hours, every 7 minutes
    state = Constellation(sats).at(t)
    reference = EarthSatellite(ISS_L1, ISS_L2, "ISS (ZARYA)", ts).at(t)
    r, v = reference.frame_xyz_and_velocity(itrs)
    np.testing.assert_allclose(state.position_ecef_m[0], r.m.T, atol=1e-3)        # 1 mm
    np.testing.assert_allclose(state.velocity_ecef_mps[0], v.m_per_s.T, atol=1e-3)  # 1 mm/s
    sub = wgs84.geographic_position_of(reference)
    np.testing.assert_allclose(np.degrees(state.latitude_rad[0]), sub.latitude.degrees, atol=1e-7)
    np.testing.assert_allclose(np.degrees(state.longitude_rad[0]), sub.longitude.degrees,
                               atol=1e-7)
    np.testing.assert_allclose(state.altitude_m[0], sub.elevation.m, atol=1e-3)
    assert state.ok.all()


def test_single_instant_has_one_row_per_satellite():
    ring = polar_ring(10, 500e3, "2026-06-21T00:00:00Z")
    state = Constellation(ring).at(timescale().utc(2026, 6, 21, 0, 5))
    assert state.position_ecef_m.shape == (10, 3)
    assert state.latitude_rad.shape == (10,)
    assert [s.id for s in ring] == [f"ring_{k:02d}" for k in range(10)]


def _teme_states(sat, seconds):
    jd0, fr0 = sat.satrec.jdsatepoch, sat.satrec.jdsatepochF
    fr = fr0 + seconds / 86400.0
    e, r_km, v_kmps = sat.satrec.sgp4_array(np.full_like(fr, jd0), fr)
    assert (e == 0).all()
    return r_km * 1e3, v_kmps * 1e3


def test_synthetic_polar_orbit_period_altitude_inclination_against_kepler():
    sat = polar_ring(1, 500e3, "2026-06-21T00:00:00Z")[0]
    a_m = RADIUS_WGS72_M + 500e3
    kepler_period_s = 2 * math.pi * math.sqrt(a_m**3 / MU_WGS72_M3PS2)   # 5676.98 s
    assert kepler_period_s == pytest.approx(5676.98, abs=0.05)
    seconds = np.arange(0.0, 3 * kepler_period_s, 1.0)
    r, v = _teme_states(sat, seconds)
    # Period: time between successive ascending-node crossings (z from - to +), interpolated.
    z = r[:, 2]
    k = np.nonzero((z[:-1] < 0) & (z[1:] >= 0))[0]
    t_node = seconds[k] - z[k] / (z[k + 1] - z[k])
    periods = np.diff(t_node)
    # SGP4 includes J2: the nodal period of a polar orbit differs from Kepler's by ~0.1 %.
    assert periods == pytest.approx(kepler_period_s, rel=2e-3)
    # Altitude: geocentric radius averaged over whole orbits, against the Kepler semi-major axis.
    radius = np.linalg.norm(r, axis=1)
    assert radius.mean() - RADIUS_WGS72_M == pytest.approx(500e3, abs=10e3)
    assert radius.std() < 10e3  # circular to within J2's short-period terms
    # Inclination: from the orbital angular momentum in the inertial TEME frame.
    h = np.cross(r, v)
    incl_deg = np.degrees(np.arccos(h[:, 2] / np.linalg.norm(h, axis=1)))
    assert incl_deg == pytest.approx(90.0, abs=0.05)
    # Circular speed sqrt(mu / a).
    assert np.linalg.norm(v, axis=1).mean() == pytest.approx(math.sqrt(MU_WGS72_M3PS2 / a_m),
                                                             rel=2e-3)


def test_polar_ring_spacing_and_walker_planes():
    ring = polar_ring(10, 500e3, "2026-06-21T00:00:00Z")
    anomalies = np.degrees([s.satrec.mo for s in ring])
    np.testing.assert_allclose(np.diff(anomalies), 36.0, atol=1e-9)
    sats = walker("delta", 12, 3, 1, 550e3, 53.0, "2026-06-21T00:00:00Z")
    raan = np.degrees([s.satrec.nodeo for s in sats]).reshape(3, 4)
    np.testing.assert_allclose(raan[:, 0], [0.0, 120.0, 240.0], atol=1e-9)
    mo = np.degrees([s.satrec.mo for s in sats]).reshape(3, 4)
    np.testing.assert_allclose(mo[1, 0] - mo[0, 0], 360.0 * 1 / 12, atol=1e-9)  # phasing F=1
    star = walker("star", 12, 3, 0, 550e3, 86.4, "2026-06-21T00:00:00Z")
    np.testing.assert_allclose(np.degrees([s.satrec.nodeo for s in star])[::4],
                               [0.0, 60.0, 120.0], atol=1e-9)
    with pytest.raises(OrbitError, match="multiple"):
        walker("delta", 10, 3, 0, 550e3, 53.0, "2026-06-21T00:00:00Z")


@pytest.mark.parametrize("mangle, message", [
    (lambda l1, l2: (l1[:68] + "0" if l1[68] != "0" else l1[:68] + "1", l2), "checksum"),
    (lambda l1, l2: (l1[:40], l2), "69 characters"),
    (lambda l1, l2: (l1, "3" + l2[1:]), "line 2"),
    (lambda l1, l2: (l1, None), "without line 2"),
])
def test_malformed_tle_lines_are_refused_with_file_and_line(tmp_path, mangle, message):
    l1, l2 = mangle(ISS_L1, ISS_L2)
    path = tmp_path / "bad.tle"
    path.write_text("ISS\n" + l1 + "\n" + (l2 + "\n" if l2 else ""))
    with pytest.raises(OrbitError, match=message) as err:
        load_tle_file(str(path))
    assert str(path) in str(err.value)
