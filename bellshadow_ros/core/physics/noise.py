"""Noise click rates per end (docs/physics.md §3).

Noise at an end is the sum of independent Poisson processes: background
light at a receiving telescope (``background_rate_hz``) and dark counts at every
detector (``dark_count_rate_hz``).  An end that measures its photon locally at
the source has no receiving telescope and sees dark counts only.  Noise
clicks have uniformly random outcomes.

Optionally the background can follow the Sun: :func:`background_from_sun_hz`
maps the Sun's elevation at a station to a rate between a night rate and a
day rate, and :func:`sun_elevation_rad` computes that elevation with
Skyfield and the DE421 ephemeris shipped by ``skyfield-data`` (never
downloaded).
"""

from __future__ import annotations

import functools

import numpy as np

from ..earth.geometry import up_vector
from .checks import check_nonneg

NIGHT_SUN_ELEVATION_RAD = np.radians(-18.0)
"""Sun elevation below which the sky is dark (astronomical twilight)."""
DAY_SUN_ELEVATION_RAD = 0.0
"""Sun elevation above which the day rate applies (sunrise)."""


def noise_rate_hz(background_rate_hz=0.0, dark_count_rate_hz=0.0, receives=True):
    """Noise click rate of one end: ``background_rate_hz * receives + dark_count_rate_hz``.

    ``receives`` is True (array or scalar) for an end behind a receiving
    telescope, False for an end measuring locally at the source.
    """
    bkg = check_nonneg("background_rate_hz", background_rate_hz)
    dc = check_nonneg("dark_count_rate_hz", dark_count_rate_hz)
    return np.where(np.asarray(receives, dtype=bool), bkg, 0.0) + dc


def background_from_sun_hz(sun_elevation_rad, night_hz=1e3, day_hz=1e5,
                           night_below_rad=NIGHT_SUN_ELEVATION_RAD,
                           day_above_rad=DAY_SUN_ELEVATION_RAD):
    """Background rate as a function of the Sun's elevation at the station.

    ``night_hz`` when the Sun is below ``night_below_rad`` (default -18 deg,
    astronomical night), ``day_hz`` above ``day_above_rad`` (default 0 deg),
    and log-linear (geometric) interpolation through twilight.
    """
    el = np.asarray(sun_elevation_rad, dtype=float)
    if np.isnan(el).any():
        raise ValueError("sun_elevation_rad contains NaN")
    night = check_nonneg("night_hz", night_hz)
    day = check_nonneg("day_hz", day_hz)
    if not day_above_rad > night_below_rad:
        raise ValueError("day_above_rad must be > night_below_rad")
    f = np.clip((el - night_below_rad) / (day_above_rad - night_below_rad), 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        geo = np.exp((1 - f) * np.log(night) + f * np.log(day))
    lin = (1 - f) * night + f * day
    # geometric interpolation needs both rates > 0; else fall back to linear
    return np.where((night > 0) & (day > 0), geo, lin)


@functools.lru_cache(maxsize=1)
def _loader():
    import warnings

    from skyfield.api import Loader
    # skyfield-data warns that its finals2000A.all is old; unused here
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        from skyfield_data import get_skyfield_data_path
        path = get_skyfield_data_path()
    return Loader(path, verbose=False)


@functools.lru_cache(maxsize=1)
def _ephemeris():
    return _loader()("de421.bsp")


def sun_direction_itrs(t):
    """Unit vector (3, ...) from the geocentre to the apparent Sun, ITRS frame.

    ``t`` is a Skyfield ``Time`` (scalar or array).  Uses the shipped DE421.
    """
    from skyfield.framelib import itrs
    eph = _ephemeris()
    xyz = eph["earth"].at(t).observe(eph["sun"]).apparent().frame_xyz(itrs).au
    return xyz / np.linalg.norm(xyz, axis=0)


def sun_elevation_rad(t, latitude_deg, longitude_deg):
    """Geometric elevation of the Sun at geodetic (WGS84) latitude/longitude.

    ``t`` a Skyfield ``Time``; latitude/longitude arrays broadcast against
    ``t``'s shape (e.g. a whole grid at one instant, or one station over an
    array of times).  The geocentric Sun direction is used: the parallax of
    the station (< 0.003 deg) and refraction are neglected.
    """
    lat = np.radians(np.asarray(latitude_deg, dtype=float))
    lon = np.radians(np.asarray(longitude_deg, dtype=float))
    if np.isnan(lat).any() or np.isnan(lon).any():
        raise ValueError("latitude_deg / longitude_deg contain NaN")
    s = sun_direction_itrs(t)
    up = np.moveaxis(up_vector(lat, lon), -1, 0)
    sin_el = up[0] * s[0] + up[1] * s[1] + up[2] * s[2]
    return np.arcsin(np.clip(sin_el, -1.0, 1.0))


def sun_direction_ecef(unix_ns: int) -> np.ndarray:
    """Unit vector (3,) from the geocentre to the Sun in the Earth-fixed frame (ITRS, taken as
    ECEF: the two differ by polar motion, < 1e-6 rad) at ``unix_ns`` ns since the Unix epoch."""
    from ..earth.time import skyfield_time
    return np.asarray(sun_direction_itrs(skyfield_time(int(unix_ns))), float).reshape(3)


def sun_background_hz(up, sun_direction, night_hz, day_hz):
    """Background rate (Hz) at ground points with unit normals ``up`` (..., 3) when the Sun is
    towards ``sun_direction`` (..., 3; the two broadcast: many points under one Sun, or one
    point under a series of Suns): :func:`background_from_sun_hz` of the Sun's elevation
    there (geocentric Sun direction: the station's parallax, < 0.003 deg, is neglected)."""
    sin_el = np.sum(np.asarray(up, float) * np.asarray(sun_direction, float), axis=-1)
    return background_from_sun_hz(np.arcsin(np.clip(sin_el, -1.0, 1.0)), night_hz, day_hz)
