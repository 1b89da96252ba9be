"""A station pair's Bell test at every instant of a pass (the paper's S +- sigma curves)."""

from __future__ import annotations

import numpy as np

from ..earth.geometry import enu_basis, geodetic_to_ecef
from ..physics.scenarios import REFERENCED, verdict_n_sigma
from .budget import pair_geometry, resolve_reference
from .montecarlo import evaluate_pairs
from .params import GroundEnd, ShadowParams


def pair_series(rng, scenario, sat_pos, sat_vel, station_b,
                params: ShadowParams = ShadowParams(), station_a=None):  # noqa: B008
    """Bell test of one satellite with a station (pair) at every instant of a series.

    ``sat_pos`` / ``sat_vel`` (n_t, 3): the satellite at each instant (e.g.
    ``Constellation.at(times)`` for one satellite); ``station_b``: the station whose link
    varies; ``station_a``: the reference of referenced scenarios.  Returns a dict of (n_t,)
    arrays: ``visible``, ``s_mean``, ``s_sigma``, ``margin`` (``s_mean - n_sigma s_sigma``),
    ``qber`` (with the QKD settings for ``"qber"``), ``passed``, ``n_undefined``.
    """
    sat_pos = np.asarray(sat_pos, float).reshape(-1, 3)
    sat_vel = np.asarray(sat_vel, float).reshape(-1, 3)
    nt = sat_pos.shape[0]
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
    res = evaluate_pairs(rng, scenario, pb, sat_pos, sat_vel, np.broadcast_to(bpos, (nt, 3)),
                          np.full(nt, station_b.latitude_deg), np.full(nt, station_b.longitude_deg),
                          refs, ri)
    enu = enu_basis(lat, lon)
    _, el, _ = pair_geometry(sat_pos, sat_vel, np.broadcast_to(bpos, (nt, 3)),
                         np.broadcast_to(enu, (nt, 3, 3)), np.zeros(1))
    visible = el[:, 0] >= np.radians(station_b.elevation_mask_deg)
    if refs is not None:
        aend = refs[0].end
        _, ael, _ = pair_geometry(sat_pos, sat_vel, np.broadcast_to(refs[0].position_m, (nt, 3)),
                              np.broadcast_to(refs[0].enu, (nt, 3, 3)), np.zeros(1))
        visible &= ael[:, 0] >= np.radians(aend.elevation_mask_deg)
    n_sigma = verdict_n_sigma(scenario, params.n_sigma)
    res["margin"] = res["s_mean"] - n_sigma * res["s_sigma"]
    res["visible"] = visible
    return res

