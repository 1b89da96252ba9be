"""The Earth: a WGS84 globe, a graticule, coastlines and borders (Natural Earth 1:110m, shipped
with the package: no network needed) and labelled cities, in 3D and on the map (static)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import rerun as rr

from ..core.earth.geometry import WGS84_A_M, WGS84_B_M, geodetic_to_ecef
from . import style

#: Cities a viewer can orient by: name, latitude degrees north, longitude degrees east.
CITIES = (
    ("New York", 40.7128, -74.0060), ("Boston", 42.3601, -71.0589),
    ("Washington", 38.9072, -77.0369), ("Los Angeles", 34.0522, -118.2437),
    ("Mexico City", 19.4326, -99.1332), ("Anchorage", 61.2181, -149.9003),
    ("Honolulu", 21.3069, -157.8583), ("Lima", -12.0464, -77.0428),
    ("Sao Paulo", -23.5505, -46.6333), ("Buenos Aires", -34.6037, -58.3816),
    ("Reykjavik", 64.1466, -21.9426), ("London", 51.5074, -0.1278), ("Paris", 48.8566, 2.3522),
    ("Berlin", 52.5200, 13.4050), ("Moscow", 55.7558, 37.6173), ("Cairo", 30.0444, 31.2357),
    ("Lagos", 6.5244, 3.3792), ("Nairobi", -1.2921, 36.8219), ("Cape Town", -33.9249, 18.4241),
    ("Mumbai", 19.0760, 72.8777), ("Singapore", 1.3521, 103.8198),
    ("Beijing", 39.9042, 116.4074), ("Tokyo", 35.6762, 139.6503),
    ("Sydney", -33.8688, 151.2093), ("Auckland", -36.8485, 174.7633),
    ("McMurdo", -77.8419, 166.6863),
)

#: Height of drawn surface features above the ellipsoid, metres (keeps them above the globe).
SURFACE_LIFT_M = 8e3


def surface_points_km(latitude_deg, longitude_deg, height_m=SURFACE_LIFT_M) -> np.ndarray:
    """ECEF positions (n, 3) in scene kilometres of geodetic points."""
    return geodetic_to_ecef(np.radians(latitude_deg), np.radians(longitude_deg),
                            height_m) * style.SCENE_PER_M


#: Natural Earth 4.1.0 1:110m country outlines (public domain), [lat, lon] degree polylines
#: (``tools/build_outlines.py``).
OUTLINES_PATH = Path(__file__).resolve().parent / "data" / "natural_earth_110m.npz"


@lru_cache(maxsize=1)
def outlines() -> dict:
    """``{"coastlines": [...], "borders": [...]}``: lists of (n, 2) [lat, lon] degree arrays."""
    with np.load(OUTLINES_PATH) as z:
        out = {}
        for name, key in (("coastlines", "coast"), ("borders", "border")):
            pts, off = z[f"{key}_lat_lon_deg"].astype(float), z[f"{key}_offsets"]
            out[name] = [pts[a:b] for a, b in zip(off[:-1], off[1:])]
    return out


def graticule_lat_lon(step_deg: float = 15.0, sample_deg: float = 2.0):
    """Parallels and meridians as lists of (n, 2) [lat, lon] degree arrays."""
    lons = np.arange(-180.0, 180.0 + 1e-9, sample_deg)
    lats = np.arange(-90.0, 90.0 + 1e-9, sample_deg)
    parallels = [np.column_stack([np.full_like(lons, lat), lons])
                 for lat in np.arange(-90.0 + step_deg, 90.0 - 1e-9, step_deg)]
    meridians = [np.column_stack([lats, np.full_like(lats, lon)])
                 for lon in np.arange(-180.0, 180.0 - 1e-9, step_deg)]
    return parallels, meridians


def log_earth(rec: rr.RecordingStream, graticule_step_deg: float = 15.0,
              label_near_deg: tuple | None = None, label_radius_deg: float = 75.0) -> None:
    """Log the static Earth: globe (WGS84 ellipsoid), graticule (equator and prime meridian
    brighter), labelled cities; and the cities on the map.

    Rerun draws labels through the globe, so with ``label_near_deg`` = (lat, lon) only the
    cities within ``label_radius_deg`` of it (the hemisphere the camera starts over) carry a
    visible label (``/world/earth/cities``); the others are points whose name shows on hover
    (``/world/earth/cities_far``).
    """
    a_km, b_km = WGS84_A_M * style.SCENE_PER_M, WGS84_B_M * style.SCENE_PER_M
    rec.log("/world/earth/globe", rr.Ellipsoids3D(
        half_sizes=[[a_km, a_km, b_km]], colors=[style.GLOBE], fill_mode="solid"), static=True)
    parallels, meridians = graticule_lat_lon(graticule_step_deg)
    lines = parallels + meridians
    strips = [surface_points_km(line[:, 0], line[:, 1]) for line in lines]
    colors = [style.EQUATOR if (abs(line[0, 0]) < 1e-9 and np.ptp(line[:, 0]) == 0)
              or (np.ptp(line[:, 1]) == 0 and abs(line[0, 1]) < 1e-9) else style.GRATICULE
              for line in lines]
    rec.log("/world/earth/graticule", rr.LineStrips3D(strips, colors=colors,
                                                      radii=rr.Radius.ui_points(0.75)),
            static=True)
    names = [c[0] for c in CITIES]
    lat = np.array([c[1] for c in CITIES])
    lon = np.array([c[2] for c in CITIES])
    near = np.ones(len(names), bool)
    if label_near_deg is not None:
        la0, lo0 = np.radians(label_near_deg)
        cos_d = (np.sin(la0) * np.sin(np.radians(lat))
                 + np.cos(la0) * np.cos(np.radians(lat)) * np.cos(np.radians(lon) - lo0))
        near = cos_d >= np.cos(np.radians(label_radius_deg))
    for entity, sel, show in (("/world/earth/cities", near, True),
                              ("/world/earth/cities_far", ~near, False)):
        if sel.any():
            rec.log(entity, rr.Points3D(
                surface_points_km(lat[sel], lon[sel]), labels=[n for n, k in zip(names, sel) if k],
                colors=style.CITY, radii=rr.Radius.ui_points(2.5), show_labels=show),
                static=True)
    rec.log("/map/cities", rr.GeoPoints(lat_lon=np.column_stack([lat, lon]),
                                        colors=style.CITY, radii=rr.Radius.ui_points(3.0)),
            static=True)
    log_outlines(rec)


def log_outlines(rec: rr.RecordingStream) -> None:
    """Coastlines and borders (:func:`outlines`) as static line strips on the globe
    (``/world/earth/coastlines``, ``/world/earth/borders``) and on the map
    (``/map/earth/...``, drawn over the tiles, and alone when the tiles cannot load)."""
    for name, color, width in (("coastlines", style.COASTLINE, 1.0),
                               ("borders", style.BORDER, 0.5)):
        lines = outlines()[name]
        rec.log(f"/world/earth/{name}", rr.LineStrips3D(
            [surface_points_km(ln[:, 0], ln[:, 1], 2e3) for ln in lines], colors=color,
            radii=rr.Radius.ui_points(width)), static=True)
        rec.log(f"/map/earth/{name}", rr.GeoLineStrings(
            lat_lon=lines, colors=color, radii=rr.Radius.ui_points(width)), static=True)
