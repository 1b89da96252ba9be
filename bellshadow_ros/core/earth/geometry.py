"""Earth and link geometry on the WGS84 ellipsoid, vectorised with numpy.

Positions are Earth-fixed (ECEF, the ``earth`` frame of REP-105) in metres, velocities in
metres per second, angles in radians. Every function broadcasts over leading axes, so one
call computes all satellite-station pairs of a constellation, or a whole ground grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..units import SPEED_OF_LIGHT_M_S

#: WGS84 semi-major axis, metres.
WGS84_A_M = 6378137.0
#: WGS84 flattening.
WGS84_F = 1.0 / 298.257223563
#: WGS84 semi-minor axis, metres.
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
_E2 = WGS84_F * (2.0 - WGS84_F)


def geodetic_to_ecef(latitude_rad, longitude_rad, height_m) -> np.ndarray:
    """ECEF position (..., 3) in metres of a WGS84 geodetic point."""
    lat, lon, h = np.broadcast_arrays(np.asarray(latitude_rad, float),
                                      np.asarray(longitude_rad, float),
                                      np.asarray(height_m, float))
    sin_lat, cos_lat = np.sin(lat), np.cos(lat)
    n = WGS84_A_M / np.sqrt(1.0 - _E2 * sin_lat**2)
    return np.stack([(n + h) * cos_lat * np.cos(lon),
                     (n + h) * cos_lat * np.sin(lon),
                     (n * (1.0 - _E2) + h) * sin_lat], axis=-1)


def ecef_to_geodetic(position_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS84 geodetic latitude (rad), longitude (rad, -pi..pi) and height (m) of ECEF points.

    Bowring's method with two refinements: sub-millimetre from the ground to GEO.
    """
    p = np.asarray(position_m, float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    lon = np.arctan2(y, x)
    rho = np.hypot(x, y)
    ep2 = _E2 / (1.0 - _E2)
    beta = np.arctan2(z * WGS84_A_M, rho * WGS84_B_M)
    for _ in range(3):
        lat = np.arctan2(z + ep2 * WGS84_B_M * np.sin(beta) ** 3,
                         rho - _E2 * WGS84_A_M * np.cos(beta) ** 3)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
    sin_lat = np.sin(lat)
    n = WGS84_A_M / np.sqrt(1.0 - _E2 * sin_lat**2)
    cos_lat = np.cos(lat)
    safe = np.abs(cos_lat) > 1e-9
    h = np.where(safe, rho / np.where(safe, cos_lat, 1.0) - n,
                 np.abs(z) - WGS84_B_M)
    return lat, lon, h


def up_vector(latitude_rad, longitude_rad) -> np.ndarray:
    """Unit ellipsoid normal (..., 3) in ECEF at a geodetic point: the local "up"."""
    lat, lon = np.broadcast_arrays(np.asarray(latitude_rad, float),
                                   np.asarray(longitude_rad, float))
    cl = np.cos(lat)
    return np.stack([cl * np.cos(lon), cl * np.sin(lon), np.sin(lat)], axis=-1)


def enu_basis(latitude_rad, longitude_rad) -> np.ndarray:
    """Unit east, north, up vectors (..., 3, 3) in ECEF at a geodetic point (rows: E, N, U)."""
    lat = np.asarray(latitude_rad, float)
    lon = np.asarray(longitude_rad, float)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    z = np.zeros_like(sl * so)
    east = np.stack([-so + z, co + z, z], axis=-1)
    north = np.stack([-sl * co, -sl * so, cl + z], axis=-1)
    up = up_vector(lat, lon)
    return np.stack([east, north, up], axis=-2)


@dataclass
class GroundLinkGeometry:
    """Geometry of satellite-to-ground links; every array has the broadcast shape of the inputs."""

    range_m: np.ndarray
    range_rate_mps: np.ndarray
    elevation_rad: np.ndarray
    azimuth_rad: np.ndarray
    light_time_s: np.ndarray

    @property
    def zenith_rad(self) -> np.ndarray:
        return 0.5 * np.pi - self.elevation_rad


def ground_links(sat_position_m, sat_velocity_mps, station_position_m, station_enu) \
        -> GroundLinkGeometry:
    """Range, range rate, elevation and azimuth of satellites seen from ground stations.

    Shapes broadcast: satellites ``(n_sat, 1, 3)`` against stations ``(1, n_gs, 3)`` (and
    ``station_enu`` ``(1, n_gs, 3, 3)`` from :func:`enu_basis`) give ``(n_sat, n_gs)`` arrays.
    Stations are Earth-fixed, so the range rate is the satellite's ECEF velocity along the
    line of sight. Azimuth is clockwise from north in [0, 2 pi).
    """
    d = np.asarray(sat_position_m, float) - np.asarray(station_position_m, float)
    range_m = np.linalg.norm(d, axis=-1)
    u = d / range_m[..., None]
    range_rate = np.sum(u * np.asarray(sat_velocity_mps, float), axis=-1)
    local = np.einsum("...ij,...j->...i", station_enu, u)
    elevation = np.arcsin(np.clip(local[..., 2], -1.0, 1.0))
    azimuth = np.mod(np.arctan2(local[..., 0], local[..., 1]), 2.0 * np.pi)
    return GroundLinkGeometry(range_m, range_rate, elevation, azimuth, range_m / SPEED_OF_LIGHT_M_S)


def line_of_sight_clear(position_a_m, position_b_m, margin_m: float = 100e3) -> np.ndarray:
    """True where the segment between two points clears the Earth plus ``margin_m``.

    The Earth is the WGS84 ellipsoid grown by the margin on both axes; the test is exact for
    that ellipsoid (coordinates are scaled to make it a unit sphere).
    """
    scale = np.array([WGS84_A_M + margin_m, WGS84_A_M + margin_m, WGS84_B_M + margin_m])
    a = np.asarray(position_a_m, float) / scale
    b = np.asarray(position_b_m, float) / scale
    d = b - a
    dd = np.sum(d * d, axis=-1)
    s = np.clip(-np.sum(a * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    closest = a + s[..., None] * d
    return np.sum(closest * closest, axis=-1) > 1.0


def space_links(position_a_m, velocity_a_mps, position_b_m, velocity_b_mps):
    """Range (m), range rate (m/s) and light time (s) between two satellites (broadcasting)."""
    d = np.asarray(position_b_m, float) - np.asarray(position_a_m, float)
    range_m = np.linalg.norm(d, axis=-1)
    dv = np.asarray(velocity_b_mps, float) - np.asarray(velocity_a_mps, float)
    range_rate = np.sum(d * dv, axis=-1) / range_m
    return range_m, range_rate, range_m / SPEED_OF_LIGHT_M_S
