"""The Earth: a WGS84 globe, a graticule and labelled cities, in 3D and on the map (static)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from ..core.geometry import WGS84_A_M, WGS84_B_M, geodetic_to_ecef
from . import style

#: Cities a viewer can orient by: name, latitude degrees north, longitude degrees east.
CITIES = (
    ("New York", 40.7128, -74.0060), ("Boston", 42.3601, -71.0589),
    ("Washington", 38.9072, -77.0369), ("Toronto", 43.6532, -79.3832),
    ("Chicago", 41.8781, -87.6298), ("Los Angeles", 34.0522, -118.2437),
    ("Mexico City", 19.4326, -99.1332), ("Vancouver", 49.2827, -123.1207),
    ("Anchorage", 61.2181, -149.9003), ("Honolulu", 21.3069, -157.8583),
    ("Bogota", 4.7110, -74.0721), ("Lima", -12.0464, -77.0428),
    ("Sao Paulo", -23.5505, -46.6333), ("Buenos Aires", -34.6037, -58.3816),
    ("Reykjavik", 64.1466, -21.9426), ("London", 51.5074, -0.1278),
    ("Paris", 48.8566, 2.3522), ("Madrid", 40.4168, -3.7038),
    ("Berlin", 52.5200, 13.4050), ("Rome", 41.9028, 12.4964),
    ("Moscow", 55.7558, 37.6173), ("Istanbul", 41.0082, 28.9784),
    ("Cairo", 30.0444, 31.2357), ("Lagos", 6.5244, 3.3792),
    ("Nairobi", -1.2921, 36.8219), ("Cape Town", -33.9249, 18.4241),
    ("Dubai", 25.2048, 55.2708), ("Mumbai", 19.0760, 72.8777),
    ("Delhi", 28.6139, 77.2090), ("Singapore", 1.3521, 103.8198),
    ("Beijing", 39.9042, 116.4074), ("Shanghai", 31.2304, 121.4737),
    ("Tokyo", 35.6762, 139.6503), ("Seoul", 37.5665, 126.9780),
    ("Sydney", -33.8688, 151.2093), ("Perth", -31.9505, 115.8605),
    ("Auckland", -36.8485, 174.7633), ("McMurdo", -77.8419, 166.6863),
)

#: Height of drawn surface features above the ellipsoid, metres (keeps them above the globe).
SURFACE_LIFT_M = 8e3


def surface_points_km(latitude_deg, longitude_deg, height_m=SURFACE_LIFT_M) -> np.ndarray:
    """ECEF positions (n, 3) in scene kilometres of geodetic points."""
    return geodetic_to_ecef(np.radians(latitude_deg), np.radians(longitude_deg),
                            height_m) * style.SCENE_PER_M


def graticule_lat_lon(step_deg: float = 15.0, sample_deg: float = 2.0):
    """Parallels and meridians as lists of (n, 2) [lat, lon] degree arrays."""
    lons = np.arange(-180.0, 180.0 + 1e-9, sample_deg)
    lats = np.arange(-90.0, 90.0 + 1e-9, sample_deg)
    parallels = [np.column_stack([np.full_like(lons, lat), lons])
                 for lat in np.arange(-90.0 + step_deg, 90.0 - 1e-9, step_deg)]
    meridians = [np.column_stack([lats, np.full_like(lats, lon)])
                 for lon in np.arange(-180.0, 180.0 - 1e-9, step_deg)]
    return parallels, meridians


def log_earth(rec: rr.RecordingStream, graticule_step_deg: float = 15.0) -> None:
    """Log the static Earth: globe (WGS84 ellipsoid), graticule (equator and prime meridian
    brighter), labelled cities; and the cities on the map."""
    a_km, b_km = WGS84_A_M * style.SCENE_PER_M, WGS84_B_M * style.SCENE_PER_M
    rec.log("/world/earth/globe", rr.Ellipsoids3D(
        half_sizes=[[a_km, a_km, b_km]], colors=[style.GLOBE], fill_mode="solid"), static=True)
    parallels, meridians = graticule_lat_lon(graticule_step_deg)
    lines = parallels + meridians
    strips = [surface_points_km(l[:, 0], l[:, 1]) for l in lines]
    colors = [style.EQUATOR if (abs(l[0, 0]) < 1e-9 and np.ptp(l[:, 0]) == 0)
              or (np.ptp(l[:, 1]) == 0 and abs(l[0, 1]) < 1e-9) else style.GRATICULE
              for l in lines]
    rec.log("/world/earth/graticule", rr.LineStrips3D(strips, colors=colors,
                                                      radii=rr.Radius.ui_points(0.75)),
            static=True)
    names = [c[0] for c in CITIES]
    lat = np.array([c[1] for c in CITIES])
    lon = np.array([c[2] for c in CITIES])
    rec.log("/world/earth/cities", rr.Points3D(
        surface_points_km(lat, lon), labels=names, colors=style.CITY,
        radii=rr.Radius.ui_points(2.5), show_labels=True), static=True)
    rec.log("/map/cities", rr.GeoPoints(lat_lon=np.column_stack([lat, lon]),
                                        colors=style.CITY, radii=rr.Radius.ui_points(3.0)),
            static=True)
