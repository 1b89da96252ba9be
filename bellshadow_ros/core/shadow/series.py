"""A station pair's Bell test at every instant of a pass (the paper's S +- sigma curves)."""

from __future__ import annotations

import numpy as np

from ..earth.geometry import enu_basis, geodetic_to_ecef, up_vector
from ..physics.noise import sun_background_hz, sun_direction_itrs
from ..physics.scenarios import REFERENCED
from .budget import pair_geometry, resolve_reference
from .montecarlo import evaluate_pairs
from .params import SUN_BACKGROUND, GroundEnd, ShadowParams


def pair_series(rng, scenario, sat_pos, sat_vel, station_b,
                params: ShadowParams = ShadowParams(), station_a=None,  # noqa: B008
                unix_ns=None):
    """Bell test of one satellite with a station (pair) at every instant of a series.

    ``sat_pos`` / ``sat_vel`` (n_t, 3): the satellite at each instant (e.g.
    ``Constellation.at(times)`` for one satellite); ``station_b``: the station whose link
    varies; ``station_a``: the reference of referenced scenarios.  Returns a dict of (n_t,)
    arrays: ``visible``, ``s_mean``, ``s_sigma``, ``margin`` (``s_mean - n_sigma s_sigma``),
    ``qber`` (with the QKD settings for ``"qber"``), ``passed``, ``n_undefined``.
    With ``params.background_model`` "sun", ``unix_ns`` (n_t,) gives each instant, and each
    station's background follows the Sun there (``background_rate_hz`` at night); the dict
    then also has ``background_b_hz`` (and ``background_a_hz``).
    """
    sat_pos = np.asarray(sat_pos, float).reshape(-1, 3)
    sat_vel = np.asarray(sat_vel, float).reshape(-1, 3)
    nt = sat_pos.shape[0]
    params = params.for_scenario(scenario)      # the scenario's n_sigma, once
    b_end = GroundEnd.from_station(station_b)
    pb = params.with_ground(b_end)
    lat, lon = np.radians(station_b.latitude_deg), np.radians(station_b.longitude_deg)
    bpos = geodetic_to_ecef(lat, lon, station_b.height_m)
    refs, ri = None, None
    if scenario in REFERENCED:
        if station_a is None:
            raise ValueError(f"{scenario}: give station_a (the reference station)")
        refs = [resolve_reference(station_a, sat_pos[0], pb)]
        ri = np.zeros(nt, int)
    backgrounds = None
    if params.background_model == SUN_BACKGROUND:
        if unix_ns is None or np.shape(unix_ns) != (nt,):
            raise ValueError("background_model sun: give unix_ns, one instant per sample")
        sun = _sun_directions(np.asarray(unix_ns, np.int64))
        day = params.day_background_rate_hz
        bg_b = sun_background_hz(up_vector(lat, lon), sun, b_end.background_rate_hz, day)
        bg_a = None
        if refs is not None:
            bg_a = sun_background_hz(refs[0].enu[2], sun, refs[0].end.background_rate_hz, day)
        backgrounds = (bg_b[:, None], None if bg_a is None else bg_a[:, None])
    res = evaluate_pairs(rng, scenario, pb, sat_pos, sat_vel, np.broadcast_to(bpos, (nt, 3)),
                          np.full(nt, station_b.latitude_deg), np.full(nt, station_b.longitude_deg),
                          refs, ri, backgrounds=backgrounds)
    if backgrounds is not None:
        res["background_b_hz"] = backgrounds[0][:, 0]
        if backgrounds[1] is not None:
            res["background_a_hz"] = backgrounds[1][:, 0]
    enu = enu_basis(lat, lon)
    _, el, _ = pair_geometry(sat_pos, sat_vel, np.broadcast_to(bpos, (nt, 3)),
                         np.broadcast_to(enu, (nt, 3, 3)), np.zeros(1))
    visible = el[:, 0] >= np.radians(station_b.elevation_mask_deg)
    if refs is not None:
        aend = refs[0].end
        _, ael, _ = pair_geometry(sat_pos, sat_vel, np.broadcast_to(refs[0].position_m, (nt, 3)),
                              np.broadcast_to(refs[0].enu, (nt, 3, 3)), np.zeros(1))
        visible &= ael[:, 0] >= np.radians(aend.elevation_mask_deg)
    res["margin"] = res["s_mean"] - params.n_sigma * res["s_sigma"]
    res["visible"] = visible
    return res



def _sun_directions(unix_ns) -> np.ndarray:
    """Unit vectors (n, 3) to the Sun (Earth-fixed) at each of ``unix_ns``: Skyfield at one
    instant a minute, interpolated linearly and renormalised (the Sun moves 0.25 deg a minute
    in that frame: the error is below 1e-5 rad)."""
    from ..earth.time import skyfield_time
    t0, t1 = int(unix_ns.min()), int(unix_ns.max())
    knots = np.arange(t0, t1 + 60 * 10**9, 60 * 10**9, dtype=np.int64)
    s = np.asarray(sun_direction_itrs(skyfield_time(knots)), float).reshape(3, -1).T
    x = (unix_ns - t0) / 1e9
    out = np.stack([np.interp(x, (knots - t0) / 1e9, s[:, i]) for i in range(3)], axis=1)
    return out / np.linalg.norm(out, axis=1, keepdims=True)

