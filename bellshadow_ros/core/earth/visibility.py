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


def _cap_runs(grid: Grid, s, gamma_rad: float):
    """The grid's cells that may lie within ``gamma_rad`` of the unit vector ``s``, as runs of
    consecutive cells: per latitude band (cells stored band after band, south to north, west
    to east at equal steps) the longitudes the cap reaches, with a margin of 1 deg plus one
    cell (geodetic and geocentric latitudes differ by < 0.2 deg); a band's run that crosses
    the antimeridian is split in two.  Returns (band, first index in band, length) of every
    run, in the order of the cells' indices (zero-length runs included)."""
    margin = np.radians(1.0 + grid.step_deg)
    g = min(np.pi, gamma_rad + margin)
    lat_s = np.arcsin(np.clip(s[2], -1.0, 1.0))
    lon_s = np.degrees(np.arctan2(s[1], s[0]))
    n_lon, phi = grid.band_cells, grid.band_latitude_rad
    keep = np.abs(phi - lat_s) <= g
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (np.cos(g) - np.sin(phi) * np.sin(lat_s)) / (np.cos(phi) * np.cos(lat_s))
    half = np.where(r <= -1.0, 180.0, np.degrees(np.arccos(np.clip(r, -1.0, 1.0))))
    half = np.where(np.isfinite(r), half, 180.0)           # a pole: every longitude
    w = 360.0 / n_lon
    j0 = np.floor((lon_s - half + 180.0) / w - 0.5).astype(np.int64) - 1
    m = np.floor((lon_s + half + 180.0) / w - 0.5).astype(np.int64) + 1 - j0 + 1
    m = np.where(keep, np.minimum(m, n_lon), 0)
    j0 = np.where(m >= n_lon, 0, j0 % n_lon)
    wrap = j0 + m > n_lon
    nb = n_lon.size
    band = np.repeat(np.arange(nb), 2)
    first = np.stack([np.zeros(nb, np.int64), j0], axis=1).ravel()
    length = np.stack([np.where(wrap, j0 + m - n_lon, 0),
                       np.where(wrap, n_lon - j0, m)], axis=1).ravel()
    return band, first, length


def _run_cells(grid: Grid, band, first, length):
    """(cell indices, index of each in its band) of runs of consecutive cells."""
    total = int(length.sum())
    offset = np.repeat(np.cumsum(length) - length, length)
    j = np.repeat(first, length) + (np.arange(total) - offset)
    return np.repeat(grid.band_start[band], length) + j, j


def _band_geometry(grid: Grid, band, length, j, sat_pos):
    """(d . up, |d|^2) of ``d`` = ``sat_pos`` - cell over runs of cells (band and length of
    each run, index in band of each cell): a cell's position and normal are its band's first
    cell's rotated about the polar axis, so per cell only the cosine of the longitude
    difference is computed; the rest is per band."""
    rho_s = float(np.hypot(sat_pos[0], sat_pos[1]))
    lon_s = float(np.arctan2(sat_pos[1], sat_pos[0]))
    z_s = float(sat_pos[2])

    def per_cell(per_band):
        return np.repeat(per_band[band], length)

    c = np.cos(per_cell(grid.band_lon0_rad - lon_s) + j * per_cell(grid.band_dlon_rad))
    d_up = per_cell(rho_s * grid.band_cos_lat) * c \
        + per_cell(z_s * grid.band_sin_lat - grid.band_p_dot_up_m)
    d2 = per_cell(rho_s * rho_s + z_s * z_s + grid.band_p2_m2 - 2.0 * z_s * grid.band_z_m) \
        - per_cell(2.0 * rho_s * grid.band_rho_m) * c
    return d_up, d2


def visible_cells(grid: Grid, sat_pos, mask_deg=0.0):
    """Indices of the cells of ``grid`` from which a satellite at ECEF ``sat_pos`` (3,) m is
    at elevation >= ``mask_deg``, and those elevations (rad)."""
    cells, el, _, _ = visible_cells_with_geometry(grid, sat_pos, mask_deg)
    return cells, el


def visible_cells_band(grid: Grid, sat_pos, mask_deg=0.0, geometry_at=None):
    """The visible cells (sorted indices) of a satellite at ECEF ``sat_pos`` (3,) m, and
    their range (m) and elevation (rad), from the satellite at ``sat_pos`` or, given, at
    ``geometry_at`` (3,) m (the same cells: the satellite a little later in a test)."""
    sat_pos = np.asarray(sat_pos, float)
    _, _, alt = ecef_to_geodetic(sat_pos)
    gamma = float(max_central_angle_rad(alt, mask_deg))
    band, first, length = _cap_runs(grid, sat_pos / np.linalg.norm(sat_pos), gamma)
    cand, j = _run_cells(grid, band, first, length)
    d_up, d2 = _band_geometry(grid, band, length, j, sat_pos)
    sin_mask = np.sin(np.radians(mask_deg))
    # el >= mask  <=>  d.up >= sin(mask) |d|
    if mask_deg >= 0:
        keep = np.flatnonzero((d_up >= 0) & (d_up * d_up >= (sin_mask * sin_mask) * d2))
    else:
        keep = np.flatnonzero(d_up >= sin_mask * np.sqrt(d2))
    if geometry_at is not None:
        d_up, d2 = _band_geometry(grid, band, length, j, np.asarray(geometry_at, float))
    d_up, d2 = d_up[keep], d2[keep]
    rng_m = np.sqrt(d2)
    return cand[keep], rng_m, np.arcsin(np.clip(d_up / rng_m, -1.0, 1.0))


def visible_cells_with_geometry(grid: Grid, sat_pos, mask_deg=0.0):
    """:func:`visible_cells` and those cells' ECEF positions (n, 3) m and up vectors (n, 3)."""
    cells, _, el = visible_cells_band(grid, sat_pos, mask_deg)
    return cells, el, grid.position_m[cells], grid.up[cells]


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
