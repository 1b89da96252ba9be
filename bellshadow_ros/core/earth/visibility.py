"""What a satellite sees: ground cells above the elevation mask, and satellites in line of sight."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph

from .geometry import WGS84_B_M, ecef_to_geodetic, line_of_sight_clear
from .grid import Grid


def max_central_angle_rad(altitude_m, elevation_mask_deg=0.0):
    """Largest geocentric angle between a ground point and the sub-satellite point from which
    a satellite at ``altitude_m`` is seen at elevation >= mask (sphere of radius WGS84 b:
    an upper bound on the ellipsoid), plus 0.5 deg of margin."""
    el = np.radians(elevation_mask_deg)
    r = WGS84_B_M
    return np.arccos(np.clip(r * np.cos(el) / (r + np.asarray(altitude_m, float)), -1, 1)) - el \
        + np.radians(0.5)


def visible_cells(grid: Grid, sat_pos, mask_deg=0.0):
    """Indices of the cells of ``grid`` from which a satellite at ECEF ``sat_pos`` (3,) m is
    at elevation >= ``mask_deg``, and those elevations (rad)."""
    sat_pos = np.asarray(sat_pos, float)
    _, _, alt = ecef_to_geodetic(sat_pos)
    s = sat_pos / np.linalg.norm(sat_pos)
    gamma = float(max_central_angle_rad(alt, mask_deg))
    # only the latitude bands the cap can reach (cells are stored band after band, south to
    # north; geodetic and geocentric latitudes differ by < 0.2 deg: 1 deg of margin)
    lat_c = np.degrees(np.arcsin(np.clip(s[2], -1.0, 1.0)))
    reach = np.degrees(gamma) + 1.0 + grid.step_deg
    band_lat = grid.latitude_deg[grid.band_start]
    k0, k1 = np.searchsorted(band_lat, [lat_c - reach, lat_c + reach])
    lo = int(grid.band_start[k0]) if k0 < band_lat.size else len(grid)
    hi = int(grid.band_start[k1]) if k1 < band_lat.size else len(grid)
    cand = lo + np.flatnonzero(grid.unit[lo:hi] @ s >= np.cos(gamma))
    d = sat_pos[None, :] - grid.position_m[cand]
    up = grid.up[cand]
    el = np.arcsin(np.clip(np.sum(d * up, axis=-1) / np.linalg.norm(d, axis=-1), -1, 1))
    keep = el >= np.radians(mask_deg)
    return cand[keep], el[keep]



def space_link_graph(sat_pos, margin_m=100e3, max_range_m=np.inf):
    """Adjacency (n, n) bool of visible space-space links: line of sight clearing the Earth plus
    ``margin_m`` (:func:`geometry.line_of_sight_clear`) and range <= ``max_range_m``."""
    p = np.asarray(sat_pos, float).reshape(-1, 3)
    n = p.shape[0]
    adj = line_of_sight_clear(p[:, None, :], p[None, :, :], margin_m)
    adj &= np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1) <= max_range_m
    adj[np.arange(n), np.arange(n)] = False
    return adj


def hop_counts(adjacency) -> np.ndarray:
    """Fewest space-space links between every two satellites (n, n) int; -1 if not joined."""
    adj = np.asarray(adjacency, bool)
    dist = csgraph.shortest_path(adj, method="D", directed=False, unweighted=True)
    return np.where(np.isfinite(dist), dist, -1).astype(np.int64)
