"""Conversions between core objects and the graph-level messages: time, stations, ephemerides,
link geometry (no physics here)."""

from __future__ import annotations

import array
from typing import NamedTuple

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.serialization import deserialize_message

from bellshadow_msgs.msg import (
    Ephemeris,
    GroundStationArray,
    LinkGeometryArray,
    SatelliteState,
    StationPasses,
)
from bellshadow_msgs.msg import GroundStation as GroundStationMsg

from ...core.earth.orbits import ConstellationState
from ...core.earth.stations import GroundStation, StationError, station_from_dict
from ...core.graph.ephemeris import satellites_from_config
from ...core.graph.inputs import (
    column_lengths_problem,
    covered_satellites,
    link_problem,
    merge_stations,
)
from ...core.graph.link_state import SampleColumns
from ...core.graph.links import KIND_SPACE_GROUND, LinkSet
from ...core.units import NS_PER_S

#: REP-105 name of the Earth-fixed frame (ECEF).
EARTH_FRAME = "earth"


def time_msg(unix_ns: int) -> TimeMsg:
    """builtin_interfaces/Time from integer nanoseconds since the Unix epoch."""
    return TimeMsg(sec=int(unix_ns // NS_PER_S), nanosec=int(unix_ns % NS_PER_S))


def time_ns(stamp: TimeMsg) -> int:
    """Integer nanoseconds since the Unix epoch of a builtin_interfaces/Time."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def station_to_msg(st: GroundStation) -> GroundStationMsg:
    return GroundStationMsg(
        id=st.id, latitude_deg=st.latitude_deg, longitude_deg=st.longitude_deg,
        height_m=st.height_m, telescope_radius_m=st.telescope_radius_m,
        detector_efficiency=st.detector_efficiency, background_rate_hz=st.background_rate_hz,
        dark_count_rate_hz=st.dark_count_rate_hz, elevation_mask_deg=st.elevation_mask_deg,
        setting_angles_deg=[float(a) for a in st.setting_angles_deg],
        setting_probabilities=[float(p) for p in st.setting_probabilities],
        hardware_in_the_loop=st.hardware_in_the_loop, source_node=st.source_node)


def station_from_msg(msg: GroundStationMsg) -> GroundStation:
    """Check and convert a GroundStation message (raises StationError naming the field)."""
    return station_from_dict({
        "id": msg.id, "latitude_deg": msg.latitude_deg, "longitude_deg": msg.longitude_deg,
        "height_m": msg.height_m, "telescope_radius_m": msg.telescope_radius_m,
        "detector_efficiency": msg.detector_efficiency,
        "background_rate_hz": msg.background_rate_hz,
        "dark_count_rate_hz": msg.dark_count_rate_hz,
        "elevation_mask_deg": msg.elevation_mask_deg,
        "setting_angles_deg": list(msg.setting_angles_deg),
        "setting_probabilities": list(msg.setting_probabilities),
        "hardware_in_the_loop": msg.hardware_in_the_loop, "source_node": msg.source_node})


def configured_inputs(cfg: dict) -> tuple[set, dict]:
    """What a node knows from its config about the graph's inputs: the configured satellite
    ids and the configured stations (``{id: GroundStation}``)."""
    sats = {s.id for s in satellites_from_config(cfg)}
    stations = {d["id"]: station_from_dict(d) for d in cfg["ground_stations"]}
    return sats, stations


def stations_from_msg(msg: GroundStationArray, refuse, configured: dict | None = None) -> dict:
    """``{id: GroundStation}`` of a GroundStationArray; each bad entry is refused on its own
    (``refuse(what, reason)``, e.g. :meth:`.diagnostics.Stats.refuse`) and left out.  With
    ``configured`` (the config's stations), a configured station the message lacks is kept
    and the message refused for it (:func:`~...core.graph.inputs.merge_stations`)."""
    stations = {}
    for s in msg.stations:
        try:
            st = station_from_msg(s)
        except StationError as e:
            refuse("station", f"station {s.id!r}: {e}")
            continue
        stations[st.id] = st
    if configured:
        stations, missing = merge_stations(configured, stations)
        if missing:
            refuse("stations", f"/ground_stations lacks configured station(s) {missing}: "
                               "kept (configured stations are not removed from outside)")
    return stations


def stations_msg(stations, unix_ns: int) -> GroundStationArray:
    msg = GroundStationArray(stations=[station_to_msg(s) for s in stations])
    msg.header.stamp = time_msg(unix_ns)
    msg.header.frame_id = EARTH_FRAME
    return msg


def ephemeris_msg(state: ConstellationState, satellites, unix_ns: int) -> Ephemeris:
    """Ephemeris message of a single-instant :class:`ConstellationState`."""
    msg = Ephemeris()
    msg.header.stamp = time_msg(unix_ns)
    msg.header.frame_id = EARTH_FRAME
    lat = np.degrees(state.latitude_rad)
    lon = np.degrees(state.longitude_rad)
    for k, sat in enumerate(satellites):
        msg.satellites.append(SatelliteState(
            id=sat.id, norad_id=sat.norad_id, source=sat.source,
            source_detail=sat.source_detail,
            position_ecef_m=state.position_ecef_m[k].tolist(),
            velocity_ecef_mps=state.velocity_ecef_mps[k].tolist(),
            latitude_deg=float(lat[k]), longitude_deg=float(lon[k]),
            altitude_m=float(state.altitude_m[k])))
    return msg


#: The float64 columns of a LinkGeometryArray, in message order (SI units, radians).
F64_FIELDS = ("range_m", "range_rate_mps", "elevation_rad", "azimuth_rad", "light_time_s",
              "eta_diffraction", "eta_atmosphere", "eta_detector", "eta_total")
#: Every column of a LinkGeometryArray, in message order (its .msg's fields but the header
#: and the satellites covered): row i of each is link i.
GEOMETRY_COLUMNS = tuple(f for f in LinkGeometryArray.get_fields_and_field_types()
                         if f not in ("header", "satellite_ids"))
#: The float64 columns a LinkSample holds after its stamp and visibility, in its order.
SAMPLE_FIELDS = ("range_m", "range_rate_mps", "elevation_rad", "light_time_s", "eta_total")
#: Kinds of link sets a GeometryReader remembers for one set of strings (more: forgotten).
MEMO_MAX = 8
#: Rows whose id checks a GeometryReader remembers (a 1000 x 100 constellation's links; more
#: are checked each time).
CHECKED_MAX = 1 << 17


def _f64(values) -> array.array:
    """float64 ``array.array`` of an array of numbers, copied as bytes (no Python float per
    entry)."""
    out = array.array("d")
    out.frombytes(np.asarray(values, np.float64).tobytes())
    return out


def links_msg(links: LinkSet, unix_ns: int, satellite_ids=()) -> LinkGeometryArray:
    """LinkGeometryArray of :class:`LinkSet` ``links`` stamped ``unix_ns`` (ns since the Unix
    epoch), covering ``satellite_ids``: one column per field, the numbers copied from the
    arrays as bytes (no Python object per link but its id strings)."""
    msg = LinkGeometryArray(satellite_ids=list(satellite_ids),
                            link_id=list(links.link_ids), end_a=list(links.end_a),
                            end_b=list(links.end_b),
                            visible=np.asarray(links.visible, bool).tolist())
    msg.header.stamp = time_msg(unix_ns)
    msg.header.frame_id = EARTH_FRAME
    kind = array.array("B")
    kind.frombytes(np.asarray(links.kind, np.uint8).tobytes())
    msg.kind = kind
    for name in F64_FIELDS:
        setattr(msg, name, _f64(getattr(links, name)))
    return msg


def links_msg_of_rows(rows, unix_ns: int) -> LinkGeometryArray:
    """LinkGeometryArray of a few LinkGeometry rows stamped ``unix_ns`` (tests, tools; a
    Python step per row: :func:`links_msg` is the ephemeris')."""
    msg = LinkGeometryArray()
    msg.header.stamp = time_msg(unix_ns)
    msg.header.frame_id = EARTH_FRAME
    for name in GEOMETRY_COLUMNS:
        column = [getattr(g, name) for g in rows]
        setattr(msg, name, column)
    return msg


class GeometryColumns(NamedTuple):
    """The columns of one LinkGeometryArray that the graph uses (n links, row i = link i):
    the ids (lists of str), ``kind`` (uint8), ``visible`` (bool) and ``values`` (n, 5)
    float64, the :data:`SAMPLE_FIELDS` (m, m/s, rad, s, 0..1); ``satellite_ids``: the
    satellites the sample covers as listed (unchecked; rows or not)."""
    stamp_ns: int
    satellite_ids: list
    link_ids: list
    end_a: list
    end_b: list
    kind: np.ndarray
    visible: np.ndarray
    values: np.ndarray

    @property
    def eta_total(self) -> np.ndarray:
        """The ``eta_total`` column (0..1 in a good message)."""
        return self.values[:, SAMPLE_FIELDS.index("eta_total")]


def geometry_columns(msg: LinkGeometryArray) -> GeometryColumns:
    """:class:`GeometryColumns` of ``msg``; ValueError naming the column when the columns
    are not all of one length (:func:`~...core.graph.inputs.column_lengths_problem`)."""
    why = column_lengths_problem([(name, len(getattr(msg, name))) for name in GEOMETRY_COLUMNS])
    if why:
        raise ValueError(why)
    n = len(msg.link_id)
    values = np.empty((n, len(SAMPLE_FIELDS)))
    for j, name in enumerate(SAMPLE_FIELDS):
        values[:, j] = np.frombuffer(getattr(msg, name), np.float64)
    return GeometryColumns(time_ns(msg.header.stamp), msg.satellite_ids, msg.link_id,
                           msg.end_a, msg.end_b,
                           np.frombuffer(msg.kind, np.uint8),
                           np.array(msg.visible, bool).reshape(n), values)


class GeometryReader:
    """The link samples of one topic's LinkGeometryArray messages.  The id checks, the rows
    kept and their satellites are remembered until the message's strings change (a topic
    repeats the same ids at every sample)."""

    def __init__(self):
        self._strings = None          # (link ids, end a, end b) the memo is of
        self._memo = {}
        # (link id, end a, end b) -> link_problem, for one set of configured satellites: a
        # sample of the visible links only names other rows at every step, the same links
        self._checked, self._checked_sats = {}, None

    def _checked_for(self, key) -> dict:
        """The rows' checks remembered for the configured satellites ``key`` (a frozenset,
        or None), forgotten when they change."""
        if key != self._checked_sats:
            self._checked, self._checked_sats = {}, key
        return self._checked

    def read(self, msg, refuse, satellites=None):
        """``(columns, samples)`` of ``msg`` (a LinkGeometryArray or its serialised bytes):
        :class:`GeometryColumns` and the space-ground links as a :class:`SampleColumns`
        (``{link id: LinkSample}``), links whose ids cannot be used
        (:func:`~...core.graph.inputs.link_problem`, against the configured ``satellites``
        when given) refused, one line per message, and left out.  None when the message is
        refused whole (``refuse("geometry", reason)``): bytes that are no LinkGeometryArray,
        columns of different lengths."""
        if isinstance(msg, (bytes, bytearray, memoryview)):
            try:
                msg = deserialize_message(bytes(msg), LinkGeometryArray)
            except Exception as e:      # rclpy raises its own types on malformed bytes
                refuse("geometry", f"not a LinkGeometryArray: {e}")
                return None
        try:
            cols = geometry_columns(msg)
        except ValueError as e:
            refuse("geometry", f"columns of different lengths: {e}")
            return None
        return cols, self.samples(cols, refuse, satellites)

    def samples(self, cols: GeometryColumns, refuse=None, satellites=None) -> SampleColumns:
        """The space-ground links of ``cols`` as a :class:`SampleColumns` (see :meth:`read`;
        without ``refuse`` no id is checked)."""
        strings = (cols.link_ids, cols.end_a, cols.end_b, cols.satellite_ids)
        if self._strings is None or self._strings != strings or len(self._memo) >= MEMO_MAX:
            self._strings, self._memo = strings, {}
        sats_key = None if satellites is None else frozenset(satellites)
        key = (cols.kind.tobytes(), refuse is None, sats_key)
        if key not in self._memo:     # the links kept, their rows and satellites: once
            ground = np.flatnonzero(cols.kind == KIND_SPACE_GROUND).tolist()
            keep, bad = ([], []) if refuse is not None else (ground, [])
            checked = self._checked_for(sats_key)
            for i in (ground if refuse is not None else ()):
                ids = (cols.link_ids[i], cols.end_a[i], cols.end_b[i])
                why = checked.get(ids)
                if why is None:
                    why = link_problem(*ids, satellites)
                    if len(checked) < CHECKED_MAX:
                        checked[ids] = why
                (bad if why else keep).append(why or i)
            index = {cols.link_ids[i]: row for row, i in enumerate(keep)}
            sats, bad_sats = covered_satellites(
                cols.satellite_ids, {cols.end_a[i] for i in keep},
                satellites if refuse is not None else None)
            self._memo[key] = (np.array(keep, np.intp), bad, index, sats, bad_sats)
        keep, bad, index, sats, bad_sats = self._memo[key]
        if bad:
            refuse("geometry", f"{len(bad)} link(s) left out, e.g. {bad[0]}")
        if bad_sats and refuse is not None:
            refuse("geometry", f"{len(bad_sats)} satellite(s) left out, e.g. {bad_sats[0]}")
        return SampleColumns(cols.stamp_ns, index, cols.visible[keep], cols.values[keep], sats)


def passes_msg(p, frame_id: str) -> StationPasses:
    """StationPasses of a :class:`~...core.graph.passes.StationPasses`."""
    m = StationPasses(station_id=p.station_id, satellite_ids=list(p.satellite_ids),
                      rise_ns=[int(x) for x in p.rise_ns],
                      elevation_rad=[float(x) for x in p.elevation_rad],
                      max_elevation_rad=[float(x) for x in p.max_elevation_rad],
                      ended_satellite_ids=[e[0] for e in p.ended],
                      ended_rise_ns=[int(e[1]) for e in p.ended],
                      ended_set_ns=[int(e[2]) for e in p.ended],
                      ended_max_elevation_rad=[float(e[3]) for e in p.ended])
    m.header.stamp = time_msg(p.stamp_ns)
    m.header.frame_id = frame_id
    return m
