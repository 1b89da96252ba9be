"""The passes of satellites over each ground station, followed sample by sample from the link
geometry the ephemeris computes (a :class:`.links.LinkSet`): a pass begins at the first sample
its satellite-station link is visible in (above the station's elevation mask) and ends at the
first it is not, or when the link leaves the set (a station left, a satellite stopped
propagating). What each station's ``stations/<id>/passes`` topic says.

    >>> tracker = PassTracker()
    >>> for sid, p in tracker.update(stamp_ns, links).items():
    ...     print(sid, p.satellite_ids, p.ended_satellite_ids)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .links import KIND_SPACE_GROUND


class StationPasses(NamedTuple):
    """One station's passes at one sample (the StationPasses message's fields): those under
    way, by rise time (``satellite_ids``, ``rise_ns``, ``elevation_rad`` now,
    ``max_elevation_rad`` so far) and those that ended at this sample (``ended``: tuples of
    satellite id, rise ns, set ns, largest elevation in radians)."""
    station_id: str
    stamp_ns: int
    satellite_ids: list
    rise_ns: list
    elevation_rad: list
    max_elevation_rad: list
    ended: list


class PassTracker:
    """Each station's passes under way, from one geometry sample after another
    (:meth:`update`)."""

    def __init__(self):
        self.up = {}            # station id -> {satellite id: [rise ns, elevation, largest]}
        self.started = False

    def update(self, stamp_ns: int, links) -> dict:
        """The sample ``links`` (a LinkSet) at ``stamp_ns``: ``{station id: StationPasses}`` of
        every station at the first sample, then of those with a pass that began or ended."""
        ground = np.flatnonzero(np.asarray(links.kind) == KIND_SPACE_GROUND)
        rows = ground[np.asarray(links.visible, bool)[ground]].tolist()
        elevation = np.asarray(links.elevation_rad, float)
        now = {}                                  # station id -> {satellite id: elevation}
        for i in rows:
            now.setdefault(links.end_b[i], {})[links.end_a[i]] = float(elevation[i])
        # every station once, at the first sample (its list of every link: start-up work)
        changed = set() if self.started else {links.end_b[i] for i in ground.tolist()}
        ended = {}
        for sid in list(self.up):
            up, seen = self.up[sid], now.get(sid, {})
            for sat in [sat for sat in up if sat not in seen]:
                rise, _, best = up.pop(sat)
                ended.setdefault(sid, []).append((sat, rise, int(stamp_ns), best))
                changed.add(sid)
            if not up:
                del self.up[sid]
        for sid, seen in now.items():
            up = self.up.setdefault(sid, {})
            for sat, el in seen.items():
                held = up.get(sat)
                if held is None:
                    up[sat] = [int(stamp_ns), el, el]
                    changed.add(sid)
                else:
                    held[1], held[2] = el, max(held[2], el)
        self.started = True
        out = {}
        for sid in sorted(changed):
            under = sorted((v[0], sat, v[1], v[2]) for sat, v in self.up.get(sid, {}).items())
            out[sid] = StationPasses(sid, int(stamp_ns), [u[1] for u in under],
                                     [u[0] for u in under], [u[2] for u in under],
                                     [u[3] for u in under], sorted(ended.get(sid, []),
                                                                   key=lambda e: e[1]))
        return out
