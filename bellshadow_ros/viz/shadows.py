"""Bell shadows: coloured cells on the globe and the map, and the visibility-shadow outline."""

from __future__ import annotations

import numpy as np
import rerun as rr

from . import style
from .earth import surface_points_km

_M_PER_DEG = 111_195.0  # mean metres per degree of great circle


def visibility_outline(latitude_deg, longitude_deg, grid_step_deg: float) -> list[np.ndarray]:
    """Outline of a set of grid cells as closed [lat, lon] degree paths (list of (n, 2)).

    Per latitude row, the westmost and eastmost listed cells (half a step outside them), joined
    up the east side and back down the west side; longitudes are unwrapped around the set's
    circular mean so a footprint across the antimeridian stays whole (the caller splits it).
    Exact for footprints with one longitude interval per row (a satellite's visibility cap
    away from the poles); a cap over a pole gives the ring of its lowest row.
    """
    lat = np.asarray(latitude_deg, float)
    lon = np.asarray(longitude_deg, float)
    if lat.size == 0:
        return []
    half = 0.5 * float(grid_step_deg)
    centre = np.degrees(np.arctan2(np.sin(np.radians(lon)).mean(), np.cos(np.radians(lon)).mean()))
    ulon = (lon - centre + 180.0) % 360.0 - 180.0 + centre
    rows = np.round(lat / grid_step_deg).astype(np.int64)
    keys = np.unique(rows)
    west, east, row_lat = [], [], []
    full_rows = 0
    for k in keys:
        m = rows == k
        lo, hi = ulon[m].min() - half, ulon[m].max() + half
        if hi - lo >= 360.0 - 2 * half:
            full_rows += 1
        west.append(lo)
        east.append(hi)
        row_lat.append(lat[m].mean())
    row_lat = np.array(row_lat)
    west, east = np.array(west), np.array(east)
    if full_rows:  # a polar cap: the ring at its equatorward edge
        edge = row_lat[0] if abs(row_lat[0]) < abs(row_lat[-1]) else row_lat[-1]
        edge = edge - half * np.sign(edge if edge != 0 else 1.0)
        ring_lon = np.linspace(-180.0, 180.0, 181)
        return [np.column_stack([np.full_like(ring_lon, edge), ring_lon])]
    south, north = row_lat[0] - half, row_lat[-1] + half
    east_side = np.column_stack([row_lat, east])
    west_side = np.column_stack([row_lat, west])[::-1]
    path = np.vstack([[south, west[0]], [south, east[0]], east_side, [north, east[-1]],
                      [north, west[-1]], west_side, [south, west[0]]])
    path[:, 1] = (path[:, 1] + 180.0) % 360.0 - 180.0
    return [path]


def shadow_key(satellite_ids) -> str:
    """Entity-path part of a shadow's owner: the satellite id, or ``constellation`` for a
    shadow of several satellites."""
    ids = list(satellite_ids)
    return ids[0] if len(ids) == 1 else ("constellation" if ids else "unnamed")


def log_shadow(rec: rr.RecordingStream, scenario: str, key: str, latitude_deg, longitude_deg,
               s_mean, in_shadow, visible, grid_step_deg: float, shadow_area_m2: float,
               visibility_area_m2: float, pass_probability=None,
               expected_shadow_area_m2: float = float("nan"),
               expected_shadow_area_sd_m2: float = float("nan")) -> None:
    """One Bell shadow of ``key`` (:func:`shadow_key`): every listed cell as a point coloured
    by :func:`style.shadow_cell_colors` (globe and map), the visibility-shadow outline, and the
    two areas (km^2) as plot scalars. Replaces the previous shadow of the same scenario and key.
    With ``pass_probability`` (one per cell, the tabulated engine), also the cells coloured by
    it (:func:`style.probability_colors`, entities ``/world/pass_probability/<scenario>/<key>``
    and ``/map/pass_probability/...``: the blueprint's "Pass probability" tabs) and the
    expected shadow area with its +-1 sd band as plot scalars."""
    lat = np.asarray(latitude_deg, float)
    lon = np.asarray(longitude_deg, float)
    colors = style.shadow_cell_colors(s_mean, in_shadow)
    step = float(grid_step_deg) if grid_step_deg > 0 else 1.0
    cell_radius_m = 0.5 * step * _M_PER_DEG
    base = f"/world/shadows/{scenario}/{key}"
    rec.log(f"{base}/cells", rr.Points3D(
        surface_points_km(lat, lon, 15e3), colors=colors,
        radii=cell_radius_m * style.SCENE_PER_M))
    rec.log(f"/map/shadows/{scenario}/{key}/cells", rr.GeoPoints(
        lat_lon=np.column_stack([lat, lon]).reshape(-1, 2), colors=colors,
        radii=cell_radius_m))
    vis = np.asarray(visible, bool)
    outline = visibility_outline(lat[vis], lon[vis], step) if vis.size else []
    from .scene import split_at_antimeridian
    segments = [s for path in outline for s in split_at_antimeridian(path) if len(s) > 1]
    rec.log(f"{base}/visibility_outline", rr.LineStrips3D(
        [surface_points_km(s[:, 0], s[:, 1], 20e3) for s in segments], colors=style.OUTLINE,
        radii=rr.Radius.ui_points(1.5)))
    rec.log(f"/map/shadows/{scenario}/{key}/visibility_outline", rr.GeoLineStrings(
        lat_lon=segments, colors=style.OUTLINE_MAP, radii=rr.Radius.ui_points(2.0)))
    rec.log(f"/plots/shadow_area/{scenario}/{key}/visibility", rr.Scalars(visibility_area_m2 / 1e6))
    rec.log(f"/plots/shadow_area/{scenario}/{key}/shadow", rr.Scalars(shadow_area_m2 / 1e6))
    if pass_probability is not None and np.size(pass_probability) == lat.size and lat.size:
        log_pass_probability(rec, scenario, key, lat, lon, pass_probability, cell_radius_m,
                             expected_shadow_area_m2, expected_shadow_area_sd_m2)


def log_pass_probability(rec: rr.RecordingStream, scenario: str, key: str, lat, lon,
                         pass_probability, cell_radius_m: float, expected_m2: float,
                         sd_m2: float) -> None:
    """A shadow's pass-probability colour map (globe and map) and its expected area (km^2,
    with the +-1 sd band) under ``/plots/shadow_area/<scenario>/<key>/expected*``."""
    colors = style.probability_colors(pass_probability)
    rec.log(f"/world/pass_probability/{scenario}/{key}", rr.Points3D(
        surface_points_km(lat, lon, 15e3), colors=colors,
        radii=cell_radius_m * style.SCENE_PER_M))
    rec.log(f"/map/pass_probability/{scenario}/{key}", rr.GeoPoints(
        lat_lon=np.column_stack([lat, lon]).reshape(-1, 2), colors=colors, radii=cell_radius_m))
    base = f"/plots/shadow_area/{scenario}/{key}"
    rec.log(f"{base}/expected", rr.Scalars(expected_m2 / 1e6))
    rec.log(f"{base}/expected_lower", rr.Scalars((expected_m2 - sd_m2) / 1e6))
    rec.log(f"{base}/expected_upper", rr.Scalars((expected_m2 + sd_m2) / 1e6))
