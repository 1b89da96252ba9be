"""Where the 3D camera starts: over the configured ground stations."""

from __future__ import annotations

import numpy as np


def look_at_deg(stations) -> tuple:
    """Latitude and longitude, degrees, the 3D camera starts over: the configured stations'
    mean direction (None, None without stations); ``stations``: dicts with ``latitude_deg``
    and ``longitude_deg``."""
    if not stations:
        return None, None
    lat = np.radians([s["latitude_deg"] for s in stations])
    lon = np.radians([s["longitude_deg"] for s in stations])
    v = np.column_stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    x, y, z = v.mean(axis=0)
    return float(np.degrees(np.arctan2(z, np.hypot(x, y)))), float(np.degrees(np.arctan2(y, x)))
