"""Satellites with orbit tracks, ground stations, and links coloured by their verdict."""

from __future__ import annotations

import numpy as np
import rerun as rr

from . import style
from .earth import surface_points_km


def split_at_antimeridian(lat_lon_deg: np.ndarray) -> list[np.ndarray]:
    """Split an (n, 2) [lat, lon] degree path where it jumps across +-180 deg longitude."""
    lat_lon_deg = np.asarray(lat_lon_deg, float).reshape(-1, 2)
    if len(lat_lon_deg) < 2:
        return [lat_lon_deg] if len(lat_lon_deg) else []
    jumps = np.nonzero(np.abs(np.diff(lat_lon_deg[:, 1])) > 180.0)[0] + 1
    return [p for p in np.split(lat_lon_deg, jumps) if len(p)]


def log_satellites(rec: rr.RecordingStream, ids, position_ecef_m, latitude_deg,
                   longitude_deg) -> None:
    """Satellites now: labelled points in 3D (ECEF, km) and sub-satellite points on the map."""
    pos = np.asarray(position_ecef_m, float).reshape(-1, 3)
    rec.log("/world/satellites", rr.Points3D(
        pos * style.SCENE_PER_M, labels=list(ids), colors=style.SATELLITE,
        radii=rr.Radius.ui_points(5.0), show_labels=True))
    rec.log("/map/satellites", rr.GeoPoints(
        lat_lon=np.column_stack([latitude_deg, longitude_deg]), colors=style.SATELLITE,
        radii=rr.Radius.ui_points(6.0)))


def log_orbit_tracks(rec: rr.RecordingStream, tracks_ecef_m, tracks_lat_lon_deg) -> None:
    """Past tracks: one 3D strip (ECEF, km) and one map ground track per satellite.

    ``tracks_ecef_m``: list of (n_i, 3) arrays; ``tracks_lat_lon_deg``: list of (n_i, 2).
    """
    strips = [np.asarray(t, float) * style.SCENE_PER_M for t in tracks_ecef_m if len(t) > 1]
    if strips:
        rec.log("/world/orbits", rr.LineStrips3D(strips, colors=style.SATELLITE[:3] + (150,),
                                                 radii=rr.Radius.ui_points(1.0)))
    ground = [seg for t in tracks_lat_lon_deg for seg in split_at_antimeridian(t)
              if len(seg) > 1]
    if ground:
        rec.log("/map/ground_tracks", rr.GeoLineStrings(
            lat_lon=ground, colors=style.SATELLITE[:3] + (170,), radii=rr.Radius.ui_points(1.5)))


def log_orbit_heads(rec: rr.RecordingStream, heads_ecef_m, heads_lat_lon_deg) -> None:
    """The newest piece of each track: from its last kept point to the satellite now, one
    two-point strip per satellite: ``heads_ecef_m`` (n, 2, 3) ECEF m in, km drawn;
    ``heads_lat_lon_deg`` (n, 2, 2) [lat, lon] degrees on the map, where a head that jumps
    across +-180 deg longitude is left out.  One array each, so that Rerun converts a
    thousand strips at once (a list of them costs 40 times as much)."""
    heads = np.asarray(heads_ecef_m, float).reshape(-1, 2, 3)
    rec.log("/world/orbits/heads", rr.LineStrips3D(
        heads * style.SCENE_PER_M, colors=style.SATELLITE[:3] + (150,),
        radii=rr.Radius.ui_points(1.0)))
    lat_lon = np.asarray(heads_lat_lon_deg, float).reshape(-1, 2, 2)
    ground = lat_lon[np.abs(lat_lon[:, 1, 1] - lat_lon[:, 0, 1]) <= 180.0]
    rec.log("/map/ground_tracks/heads", rr.GeoLineStrings(
        lat_lon=ground, colors=style.SATELLITE[:3] + (170,), radii=rr.Radius.ui_points(1.5)))


def log_stations(rec: rr.RecordingStream, ids, latitude_deg, longitude_deg, height_m) -> None:
    """Ground stations: labelled points in 3D and on the map (log again on every change)."""
    lat = np.asarray(latitude_deg, float)
    lon = np.asarray(longitude_deg, float)
    rec.log("/world/stations", rr.Points3D(
        surface_points_km(lat, lon, np.asarray(height_m, float) + 12e3), labels=list(ids),
        colors=style.STATION, radii=rr.Radius.ui_points(4.0), show_labels=True))
    rec.log("/map/stations", rr.GeoPoints(
        lat_lon=np.column_stack([lat, lon]).reshape(-1, 2), colors=style.STATION,
        radii=rr.Radius.ui_points(5.0)))


def log_links(rec: rr.RecordingStream, link_ids, end_a_ecef_m, end_b_ecef_m, verdicts) -> None:
    """Visible links as straight lines (3D, km), coloured by verdict.

    ``verdicts``: per link ``True`` (latest Bell test passed), ``False`` (failed) or ``None``
    (no test yet). Logging an empty list clears the links.
    """
    a = np.asarray(end_a_ecef_m, float).reshape(-1, 3) * style.SCENE_PER_M
    b = np.asarray(end_b_ecef_m, float).reshape(-1, 3) * style.SCENE_PER_M
    # one (n, 2, 3) array, not n strips: Rerun converts it at once (thousands of links)
    colors = np.array([style.verdict_color(v) for v in verdicts], np.uint8).reshape(len(a), 4)
    rec.log("/world/links", rr.LineStrips3D(
        np.stack([a, b], axis=1), colors=colors, labels=list(link_ids),
        radii=rr.Radius.ui_points(2.0), show_labels=False))
