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


def _cap_candidates(grid: Grid, s, gamma_rad: float) -> np.ndarray:
    """Cell indices (sorted) of the grid's cells that may lie within ``gamma_rad`` of the unit
    vector ``s``: per latitude band (cells stored band after band, south to north, west to
    east at equal steps) the longitudes the cap reaches, with a margin of 1 deg plus one cell
    (geodetic and geocentric latitudes differ by < 0.2 deg)."""
    margin = np.radians(1.0 + grid.step_deg)
    g = min(np.pi, gamma_rad + margin)
    lat_s = np.arcsin(np.clip(s[2], -1.0, 1.0))
    lon_s = np.degrees(np.arctan2(s[1], s[0]))
    start = grid.band_start
    n_lon = np.diff(np.append(start, len(grid)))
    phi = np.radians(grid.latitude_deg[start])
    keep = np.abs(phi - lat_s) <= g
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (np.cos(g) - np.sin(phi) * np.sin(lat_s)) / (np.cos(phi) * np.cos(lat_s))
    half = np.where(r <= -1.0, 180.0, np.degrees(np.arccos(np.clip(r, -1.0, 1.0))))
    half = np.where(np.isfinite(r), half, 180.0)           # a pole: every longitude
    w = 360.0 / n_lon
    j0 = np.floor((lon_s - half + 180.0) / w - 0.5).astype(np.int64) - 1
    m = np.floor((lon_s + half + 180.0) / w - 0.5).astype(np.int64) + 1 - j0 + 1
    m = np.where(keep, np.minimum(m, n_lon), 0)
    j0 = np.where(m >= n_lon, 0, j0)
    total = int(m.sum())
    band = np.repeat(np.arange(start.size), m)
    first = np.repeat(np.cumsum(m) - m, m)
    j = (np.repeat(j0, m) + np.arange(total) - first) % np.repeat(n_lon, m)
    return np.sort(start[band] + j)


def visible_cells(grid: Grid, sat_pos, mask_deg=0.0):
    """Indices of the cells of ``grid`` from which a satellite at ECEF ``sat_pos`` (3,) m is
    at elevation >= ``mask_deg``, and those elevations (rad)."""
    cells, el, _, _ = visible_cells_with_geometry(grid, sat_pos, mask_deg)
    return cells, el


def visible_cells_with_geometry(grid: Grid, sat_pos, mask_deg=0.0):
    """:func:`visible_cells` and those cells' ECEF positions (n, 3) m and up vectors (n, 3)."""
    sat_pos = np.asarray(sat_pos, float)
    _, _, alt = ecef_to_geodetic(sat_pos)
    s = sat_pos / np.linalg.norm(sat_pos)
    gamma = float(max_central_angle_rad(alt, mask_deg))
    cand = _cap_candidates(grid, s, gamma)
    pos, up = grid.position_m[cand], grid.up[cand]
    d = sat_pos[None, :] - pos
    el = np.arcsin(np.clip(np.einsum("ij,ij->i", d, up)
                           / np.sqrt(np.einsum("ij,ij->i", d, d)), -1, 1))
    keep = np.flatnonzero(el >= np.radians(mask_deg))
    return cand[keep], el[keep], pos[keep], up[keep]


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
