"""Ground grids for whole-Earth shadows (docs/physics.md §6).

Two kinds, both with cell centres in WGS84 geodetic latitude/longitude (degrees) and cell
areas in square metres on the authalic sphere (radius :data:`AUTHALIC_RADIUS_M`, the sphere
of the WGS84 ellipsoid's area), so the areas of a whole grid add up to the Earth's:

``"latlon"``
    regular latitude/longitude cells of ``step_deg`` on both axes; a cell between latitudes
    phi1 and phi2 has area ``R**2 * dlon * (sin phi2 - sin phi1)`` (small near the poles).
``"equal_area"``
    latitude bands of ``step_deg``; band ``i`` is cut into
    ``max(1, round(360 cos(phi_i) / step_deg))`` equal cells, so every cell's area is within a
    few per cent of ``(R step)**2`` (exactly equal inside a band).

>>> g = make_grid(1.0)
>>> len(g), round(g.area_m2.sum() / 1e12, 1)   # cells, million km^2
(64800, 510.1)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from .geometry import enu_basis, geodetic_to_ecef, up_vector

#: Radius of the sphere with the WGS84 ellipsoid's surface area, metres.
AUTHALIC_RADIUS_M = 6371007.1809

GRID_KINDS = ("latlon", "equal_area")


@dataclass
class Grid:
    """Cell centres (degrees), areas (m^2) and Earth-fixed positions (m) of a ground grid.

    ``band`` is the latitude band index of every cell and ``band_start`` the first cell of
    each band (cells are stored band after band, west to east): neighbours are cheap to find.
    """

    kind: str
    step_deg: float
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    area_m2: np.ndarray
    band: np.ndarray
    band_start: np.ndarray
    position_m: np.ndarray = field(repr=False)
    unit: np.ndarray = field(repr=False)

    def __len__(self):
        return self.latitude_deg.size

    def enu(self, cells) -> np.ndarray:
        """East, north, up bases (n, 3, 3) of the given cell indices."""
        return enu_basis(np.radians(self.latitude_deg[cells]),
                         np.radians(self.longitude_deg[cells]))

    @cached_property
    def up(self) -> np.ndarray:
        """Unit ellipsoid normals (n, 3) of every cell (computed once, read-only)."""
        u = up_vector(np.radians(self.latitude_deg), np.radians(self.longitude_deg))
        u.flags.writeable = False
        return u

    # Per latitude band (cells of a band are its first cell rotated about the polar axis at
    # equal steps): what :func:`..visibility.visible_cells_band` needs, computed once.
    @cached_property
    def band_cells(self) -> np.ndarray:
        """Cells in each band."""
        return np.diff(np.append(self.band_start, len(self)))

    @cached_property
    def band_latitude_rad(self) -> np.ndarray:
        return np.radians(self.latitude_deg[self.band_start])

    @cached_property
    def band_cos_lat(self) -> np.ndarray:
        return np.cos(self.band_latitude_rad)

    @cached_property
    def band_sin_lat(self) -> np.ndarray:
        return np.sin(self.band_latitude_rad)

    @cached_property
    def band_rho_m(self) -> np.ndarray:
        """Distance of a band's cells from the polar axis, m."""
        p = self.position_m[self.band_start]
        return np.hypot(p[:, 0], p[:, 1])

    @cached_property
    def band_z_m(self) -> np.ndarray:
        return self.position_m[self.band_start, 2].copy()

    @cached_property
    def band_p_dot_up_m(self) -> np.ndarray:
        """position . normal of a band's cells, m."""
        return self.band_rho_m * self.band_cos_lat + self.band_z_m * self.band_sin_lat

    @cached_property
    def band_p2_m2(self) -> np.ndarray:
        return self.band_rho_m ** 2 + self.band_z_m ** 2

    @cached_property
    def band_lon0_rad(self) -> np.ndarray:
        """Longitude of a band's first cell, rad."""
        return np.radians(self.longitude_deg[self.band_start])

    @cached_property
    def band_dlon_rad(self) -> np.ndarray:
        """Longitude step between a band's cells, rad."""
        return 2.0 * np.pi / self.band_cells

    @property
    def total_area_m2(self) -> float:
        return float(self.area_m2.sum())


def grid_cells(step_deg: float, kind: str) -> int | None:
    """Cells of ``make_grid(step_deg, kind)`` without making it; None if 180 / step_deg is
    not whole."""
    n_lat = 180.0 / step_deg
    if abs(n_lat - round(n_lat)) > 1e-6:
        return None
    n_lat = int(round(n_lat))
    if kind == "latlon":
        return n_lat * int(round(360.0 / step_deg))
    lat_c = -90.0 + step_deg * (np.arange(n_lat) + 0.5)
    return int(np.maximum(1, np.round(360.0 * np.cos(np.radians(lat_c)) / step_deg)).sum())


@lru_cache(maxsize=4)
def shared_grid(step_deg: float, kind: str) -> Grid:
    """:func:`make_grid` made once per process and kept (worker processes rebuild a grid from
    its step and kind instead of receiving it)."""
    return make_grid(step_deg, kind)


def make_grid(step_deg: float = 1.0, kind: str = "latlon") -> Grid:
    """A whole-Earth grid of ``kind`` (:data:`GRID_KINDS`) with cells of ``step_deg`` degrees.

    ``180 / step_deg`` must be a whole number (e.g. 1, 0.5, 0.25, 2, 5).
    """
    if kind not in GRID_KINDS:
        raise ValueError(f"grid kind must be one of {GRID_KINDS}, got {kind!r}")
    step = float(step_deg)
    if not np.isfinite(step) or step <= 0 or step > 90:
        raise ValueError(f"grid step_deg must be in (0, 90], got {step_deg!r}")
    n_lat = 180.0 / step
    if abs(n_lat - round(n_lat)) > 1e-6:
        raise ValueError(f"grid step_deg={step_deg!r}: 180 / step_deg must be a whole number")
    n_lat = int(round(n_lat))
    edges = np.radians(-90.0 + step * np.arange(n_lat + 1))
    lat_c = -90.0 + step * (np.arange(n_lat) + 0.5)
    band_area = AUTHALIC_RADIUS_M ** 2 * 2 * np.pi * np.diff(np.sin(edges))
    if kind == "latlon":
        n_lon = np.full(n_lat, int(round(360.0 / step)))
    else:
        n_lon = np.maximum(1, np.round(360.0 * np.cos(np.radians(lat_c)) / step)).astype(int)
    band = np.repeat(np.arange(n_lat), n_lon)
    band_start = np.concatenate([[0], np.cumsum(n_lon)[:-1]])
    k = np.arange(band.size) - band_start[band]
    lon = -180.0 + (k + 0.5) * 360.0 / n_lon[band]
    lat = lat_c[band]
    area = (band_area / n_lon)[band]
    pos = geodetic_to_ecef(np.radians(lat), np.radians(lon), 0.0)
    unit = pos / np.linalg.norm(pos, axis=-1, keepdims=True)
    return Grid(kind, step, lat, lon, area, band, band_start, pos, unit)


def neighbours(grid: Grid, cells) -> np.ndarray:
    """Indices (n, 4) of the west, east, south and north neighbours of ``cells`` (-1: none).

    South/north neighbours are the cells of the adjacent band nearest in longitude.
    """
    cells = np.asarray(cells)
    b = grid.band[cells]
    start = grid.band_start
    n_band = np.diff(np.concatenate([start, [len(grid)]]))
    k = cells - start[b]
    out = np.full((cells.size, 4), -1, dtype=np.int64)
    out[:, 0] = start[b] + (k - 1) % n_band[b]
    out[:, 1] = start[b] + (k + 1) % n_band[b]
    for col, db in ((2, -1), (3, 1)):
        nb = b + db
        ok = (nb >= 0) & (nb < n_band.size)
        nbc = np.clip(nb, 0, n_band.size - 1)
        kk = np.floor((grid.longitude_deg[cells] + 180.0) / 360.0 * n_band[nbc]).astype(np.int64)
        kk = np.clip(kk, 0, n_band[nbc] - 1)
        out[:, col] = np.where(ok, start[nbc] + kk, -1)
    return out
