"""Passes of satellites over stations (Skyfield's ``find_events``) and two stations' common
windows: when a run's links can exist at all.

    >>> for p in station_passes(satellites, station, "2026-06-21T00:00:00Z", 900.0):
    ...     print(p.satellite_id, p.rise_utc, p.max_elevation_deg, p.set_utc)
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta, timezone

from skyfield.api import wgs84

from .orbits import timescale
from .time import utc_to_unix_ns


@dataclass(frozen=True)
class Pass:
    """One satellite above one station's elevation mask: rise, culmination and set (ISO 8601
    UTC; ``rise_utc`` / ``set_utc`` are the window's own ends when the pass is under way at
    its start or at its end, ``rising`` / ``setting`` then False), the largest elevation in
    degrees and when (``culmination_utc``; at a window end when the pass culminates outside
    it)."""

    satellite_id: str
    station_id: str
    rise_utc: str
    culmination_utc: str
    max_elevation_deg: float
    set_utc: str
    rising: bool = True
    setting: bool = True

    @property
    def duration_s(self) -> float:
        return (utc_to_unix_ns(self.set_utc) - utc_to_unix_ns(self.rise_utc)) / 1e9


def _iso(t) -> str:
    """ISO 8601 UTC of a Skyfield time, to the nearest millisecond."""
    dt = t.utc_datetime() + timedelta(microseconds=500)
    return dt.strftime("%Y-%m-%dT%H:%M:%S.") + f"{dt.microsecond // 1000:03d}Z"


def station_passes(satellites, station, start_utc: str, duration_s: float,
                   mask_deg: float | None = None) -> list:
    """Every :class:`Pass` of ``satellites`` (:class:`.orbits.Satellite`) over ``station`` (a
    :class:`.stations.GroundStation`) in ``[start_utc, start_utc + duration_s]``, above
    ``mask_deg`` (default: the station's ``elevation_mask_deg``), in time order."""
    ts = timescale()
    start = _datetime(start_utc)
    t0 = ts.from_datetime(start)
    t1 = ts.from_datetime(start + timedelta(seconds=float(duration_s)))
    mask = station.elevation_mask_deg if mask_deg is None else float(mask_deg)
    where = wgs84.latlon(station.latitude_deg, station.longitude_deg, station.height_m)
    out = []
    for sat in satellites:
        es = sat.to_skyfield(ts)

        def elevation_deg(t):
            return float((es - where).at(t).altaz()[0].degrees)
        times, events = es.find_events(where, t0, t1, altitude_degrees=mask)
        cur = None           # [rise, rising, best_t, best_el] of the pass under way
        if elevation_deg(t0) >= mask:
            cur = [t0, False, t0, elevation_deg(t0)]
        for t, e in zip(times, events):
            if e == 0:
                cur = [t, True, t, elevation_deg(t)]
            elif e == 1:
                if cur is None:
                    cur = [t0, False, t0, elevation_deg(t0)]
                el = elevation_deg(t)
                if el > cur[3]:
                    cur[2], cur[3] = t, el
            elif e == 2 and cur is not None:
                out.append(_pass(sat.id, station.id, cur, t, True, elevation_deg(t)))
                cur = None
        if cur is not None:
            out.append(_pass(sat.id, station.id, cur, t1, False, elevation_deg(t1)))
    return sorted(out, key=lambda p: (p.rise_utc, p.satellite_id))


def _pass(sat_id, station_id, cur, t_set, setting, el_set):
    rise, rising, best_t, best_el = cur
    if el_set > best_el:
        best_t, best_el = t_set, el_set
    return Pass(sat_id, station_id, _iso(rise), _iso(best_t), round(best_el, 3), _iso(t_set),
                rising, setting)


def common_windows(passes_a, passes_b) -> list:
    """``(satellite_id, start_utc, end_utc)`` where one satellite is above both stations' masks
    (the overlaps of two stations' passes by the same satellite), in time order."""
    out = []
    for pa in passes_a:
        for pb in passes_b:
            if pa.satellite_id != pb.satellite_id:
                continue
            lo = max(utc_to_unix_ns(pa.rise_utc), utc_to_unix_ns(pb.rise_utc))
            hi = min(utc_to_unix_ns(pa.set_utc), utc_to_unix_ns(pb.set_utc))
            if hi > lo:
                out.append((pa.satellite_id, max(pa.rise_utc, pb.rise_utc, key=utc_to_unix_ns),
                            min(pa.set_utc, pb.set_utc, key=utc_to_unix_ns)))
    return sorted(out, key=lambda w: utc_to_unix_ns(w[1]))


def _datetime(utc: str) -> datetime:
    ns = utc_to_unix_ns(utc)
    return datetime.fromtimestamp(ns // 1_000_000_000, tz=timezone.utc) + timedelta(
        microseconds=(ns % 1_000_000_000) // 1000)
