"""SceneRecorder: the state that spans messages (tracks, verdicts, positions) over the log
functions. Every method takes the sim time of its data (integer ns since the Unix epoch) and
plain arrays; the node converts messages into these calls."""

from __future__ import annotations

import collections

import numpy as np
import rerun as rr

from ..core.earth.geometry import geodetic_to_ecef
from . import plots, scene, shadows
from .blueprint import TIMELINE, log_map_region
from .earth import log_earth
from .legend import log_legend

__all__ = ["SceneRecorder", "TIMELINE"]


class SceneRecorder:
    """Log the graph's state to ``rec``.

    ``track_s``: sim seconds of past track kept per satellite; ``track_step_s``: sim seconds
    between kept track points.
    """

    def __init__(self, rec: rr.RecordingStream, track_s: float = 5700.0,
                 track_step_s: float = 30.0, max_plotted_links: int | None = None):
        self.rec = rec
        self.max_plotted_links = max_plotted_links   # None: every link's tests are plotted
        self.track_ns = int(track_s * 1e9)
        self.track_step_ns = max(1, int(track_step_s * 1e9))
        self._tracks: dict[str, collections.deque] = {}
        self._tracked: set = set()
        self._sat_at: collections.OrderedDict = collections.OrderedDict()  # stamp -> {id: pos}
        self._sat_latest: dict[str, np.ndarray] = {}
        self._stations_m: dict[str, np.ndarray] = {}
        self._verdicts: dict[str, bool] = {}
        self._last_test_ns: dict[str, int] = {}  # newest test per link, ns
        self._reference_ns = None  # sim time of the last reference-line points
        self._tests_seen: dict[str, collections.OrderedDict] = {}
        self._styled: set[str] = set()
        self._left_out: set[str] = set()     # links with tests beyond max_plotted_links
        self._last_stations = None
        self.counts = collections.Counter()

    # ------------------------------------------------------------------ time
    def set_time(self, unix_ns: int) -> None:
        self.rec.set_time(TIMELINE, timestamp=np.datetime64(int(unix_ns), "ns"))

    def start(self, look_at_deg: tuple | None = None) -> None:
        """Static content: the Earth (city labels near ``look_at_deg`` = (lat, lon) if given),
        the map's region around it (:func:`.blueprint.log_map_region`), the legend and the
        plot styles of the reference lines."""
        self._look_at = look_at_deg
        log_earth(self.rec, label_near_deg=look_at_deg)
        log_map_region(self.rec, look_at_deg)
        log_legend(self.rec)
        plots.log_reference_styles(self.rec)

    def restate(self, rec) -> None:
        """Log the static content and the latest stations again to ``rec`` (a new .rrd part,
        so that it opens on its own too)."""
        log_earth(rec, label_near_deg=getattr(self, "_look_at", None))
        log_map_region(rec, getattr(self, "_look_at", None))
        log_legend(rec)
        plots.log_reference_styles(rec)
        if self._last_stations is not None:
            unix_ns, ids, lat, lon, h = self._last_stations
            rec.set_time(TIMELINE, timestamp=np.datetime64(int(unix_ns), "ns"))
            scene.log_stations(rec, ids, lat, lon, h)
        self._tracked = set()   # the next update logs the whole tracks (into every stream)

    # ------------------------------------------------------------------ satellites
    def ephemeris(self, unix_ns: int, ids, position_ecef_m, latitude_deg,
                  longitude_deg) -> None:
        """All satellites at one instant: points, tracks, sub-satellite points."""
        ids = list(ids)
        pos = np.asarray(position_ecef_m, float).reshape(-1, 3)
        lat = np.asarray(latitude_deg, float)
        lon = np.asarray(longitude_deg, float)
        if not (len(ids) == len(pos) == lat.size == lon.size):
            raise ValueError(f"ephemeris: {len(ids)} ids, {len(pos)} positions, {lat.size} "
                             f"latitudes, {lon.size} longitudes")
        self.set_time(unix_ns)
        scene.log_satellites(self.rec, ids, pos, lat, lon)
        grew = False
        for k, sid in enumerate(ids):
            track = self._tracks.setdefault(sid, collections.deque())
            if not track or unix_ns - track[-1][0] >= self.track_step_ns or unix_ns < track[-1][0]:
                track.append((unix_ns, pos[k], lat[k], lon[k]))
                grew = True
            while track and unix_ns - track[0][0] > self.track_ns:
                track.popleft()
        live = [self._tracks[s] for s in ids]
        if grew or set(ids) != self._tracked:
            # The kept points change every track_step_s: the whole track is logged then only
            # (it is most of the recording's bytes otherwise), and a two-point head from the
            # newest kept point to the satellite on every update.
            self._tracked = set(ids)
            scene.log_orbit_tracks(
                self.rec, [np.array([p for _, p, _, _ in t]) for t in live],
                [np.array([[la, lo] for _, _, la, lo in t]) for t in live])
        last_pos = np.array([t[-1][1] for t in live], float).reshape(-1, 3)
        last_lat_lon = np.array([(t[-1][2], t[-1][3]) for t in live], float).reshape(-1, 2)
        scene.log_orbit_heads(self.rec, np.stack([last_pos, pos], axis=1),
                              np.stack([last_lat_lon, np.column_stack([lat, lon])], axis=1))
        snapshot = dict(zip(ids, pos))
        self._sat_at[int(unix_ns)] = snapshot
        while len(self._sat_at) > 16:
            self._sat_at.popitem(last=False)
        self._sat_latest.update(snapshot)
        self.counts["ephemerides"] += 1

    # ------------------------------------------------------------------ stations
    def stations(self, unix_ns: int, ids, latitude_deg, longitude_deg, height_m) -> None:
        """The station registry (replaces the previous one)."""
        lat = np.asarray(latitude_deg, float)
        lon = np.asarray(longitude_deg, float)
        h = np.asarray(height_m, float)
        self.set_time(unix_ns)
        scene.log_stations(self.rec, list(ids), lat, lon, h)
        self._last_stations = (int(unix_ns), list(ids), lat, lon, h)
        ecef = geodetic_to_ecef(np.radians(lat), np.radians(lon), h).reshape(-1, 3)
        self._stations_m = dict(zip(list(ids), ecef))
        self.counts["station_updates"] += 1

    # ------------------------------------------------------------------ links
    def _end_position(self, end: str, sats: dict) -> np.ndarray | None:
        if end in sats:
            return sats[end]
        if end in self._stations_m:
            return self._stations_m[end]
        return self._sat_latest.get(end)

    def links(self, unix_ns: int, link_ids, end_a, end_b, visible) -> None:
        """Link geometry at one instant: draws the visible links, coloured by verdict.

        Links whose ends are not known yet (no ephemeris or station for them) are counted in
        ``counts['links_unplaced']`` and not drawn.
        """
        sats = self._sat_at.get(int(unix_ns), self._sat_latest)
        ids, a_pos, b_pos, verdicts = [], [], [], []
        for lid, a, b, vis in zip(link_ids, end_a, end_b, visible):
            if not vis:
                continue
            pa, pb = self._end_position(a, sats), self._end_position(b, sats)
            if pa is None or pb is None:
                self.counts["links_unplaced"] += 1
                continue
            ids.append(lid)
            a_pos.append(pa)
            b_pos.append(pb)
            verdicts.append(self._verdicts.get(lid))
        self.set_time(unix_ns)
        scene.log_links(self.rec, ids, np.array(a_pos).reshape(-1, 3),
                        np.array(b_pos).reshape(-1, 3), verdicts)
        self.counts["link_updates"] += 1

    # ------------------------------------------------------------------ Bell tests
    def bell_test(self, unix_ns: int, link_id: str, s_mean: float, s_sigma: float,
                  n_sigma: float, passed: bool, qber: float, coincidence_rate_hz: float,
                  n_undefined_runs: int = 0) -> bool:
        """One link's Bell test (a test with undefined runs has no S: a gap in the S plot, not
        the mean of its defined runs); returns False (and logs nothing) for a repeat of a test
        already logged at the same sim time (``/bell_tests`` repeats every link's latest test,
        and the
        per-link topics overlap it). The link's verdict follows its newest test."""
        ns = int(unix_ns)
        seen = self._tests_seen.setdefault(link_id, collections.OrderedDict())
        if ns in seen:
            self.counts["bell_tests_repeated"] += 1
            return False
        seen[ns] = None
        while len(seen) > 512:
            seen.popitem(last=False)
        if ns >= self._last_test_ns.get(link_id, ns):
            self._last_test_ns[link_id] = ns
            self._verdicts[link_id] = bool(passed)
        if link_id not in self._styled:
            if self.max_plotted_links is not None and \
                    len(self._styled) >= self.max_plotted_links:
                self._not_plotted(link_id)
                return False
            plots.log_plot_styles(self.rec, link_id, n_sigma)
            self._styled.add(link_id)
        self.set_time(unix_ns)
        if n_undefined_runs:
            s_mean = s_sigma = float("nan")
        plots.log_bell_test(self.rec, link_id, s_mean, s_sigma, n_sigma, qber,
                            coincidence_rate_hz)
        if ns != self._reference_ns:
            plots.log_reference_lines(self.rec)
            self._reference_ns = ns
        self.counts["bell_tests"] += 1
        return True

    def _not_plotted(self, link_id: str) -> None:
        """A test of a link beyond ``max_plotted_links``: counted, its verdict kept, and the
        viewer told (once per tenfold more links) how many links are not plotted."""
        self.counts["bell_tests_not_plotted"] += 1
        left = self._left_out
        if link_id in left:
            return
        left.add(link_id)
        if len(left) in (1, 10, 100, 1000, 10000, 100000):
            self.rec.log("/plots/thinned", rr.TextDocument(
                f"S, QBER and rate are plotted for the first {self.max_plotted_links} links "
                f"with tests (recorder.max_plotted_links); at least {len(left)} more links' "
                "tests are not plotted: they are in the run summary and in the bag, and "
                "their verdicts colour the links."), static=True)

    def verdict(self, link_id: str) -> bool | None:
        return self._verdicts.get(link_id)

    # ------------------------------------------------------------------ shadows
    def shadow(self, unix_ns: int, scenario: str, satellite_ids, latitude_deg, longitude_deg,
               s_mean, in_shadow, visible, grid_step_deg: float, shadow_area_m2: float,
               visibility_area_m2: float, pass_probability=None,
               expected_shadow_area_m2: float = float("nan"),
               expected_shadow_area_sd_m2: float = float("nan")) -> None:
        """One Bell shadow (replaces the previous one of the same scenario and satellite);
        ``pass_probability`` (per cell, or None / empty) adds its colour map and the expected
        area (:func:`.shadows.log_pass_probability`).

        Raises ``ValueError`` naming the field when the per-cell arrays differ in length, or
        a pass probability lies outside [0, 1].
        """
        if pass_probability is not None and np.size(pass_probability) == 0:
            pass_probability = None
        if pass_probability is not None:
            q = np.asarray(pass_probability, float)
            if np.size(q) != np.size(latitude_deg):
                raise ValueError(f"BellShadow.pass_probability: {q.size} values for "
                                 f"{np.size(latitude_deg)} cells")
            if not np.all((q >= 0) & (q <= 1)):
                raise ValueError("BellShadow.pass_probability: values outside [0, 1]")
        n = np.size(latitude_deg)
        for name, arr in (("longitude_deg", longitude_deg), ("s_mean", s_mean),
                          ("in_shadow", in_shadow), ("visible", visible)):
            if np.size(arr) != n:
                raise ValueError(f"BellShadow.{name}: {np.size(arr)} values for {n} cells")
        self.set_time(unix_ns)
        shadows.log_shadow(self.rec, scenario, shadows.shadow_key(satellite_ids), latitude_deg,
                           longitude_deg, s_mean, in_shadow, visible, grid_step_deg,
                           shadow_area_m2, visibility_area_m2, pass_probability,
                           expected_shadow_area_m2, expected_shadow_area_sd_m2)
        self.counts["shadows"] += 1
