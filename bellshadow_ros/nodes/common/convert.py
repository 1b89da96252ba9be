"""Conversions between core objects and the graph-level messages: time, stations, ephemerides,
link geometry (no physics here)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg

from bellshadow_msgs.msg import (
    Ephemeris,
    GroundStationArray,
    LinkGeometry,
    LinkGeometryArray,
    SatelliteState,
    StationPasses,
)
from bellshadow_msgs.msg import GroundStation as GroundStationMsg

from ...core.earth.orbits import ConstellationState
from ...core.earth.stations import GroundStation, StationError, station_from_dict
from ...core.graph.ephemeris import satellites_from_config
from ...core.graph.inputs import link_problem, merge_stations
from ...core.graph.link_state import LinkSample, SampleColumns
from ...core.graph.links import KIND_SPACE_GROUND, LinkSet
from ...core.units import NS_PER_S
from .geometry_cdr import F64_FIELDS

_F64 = {name: i for i, name in enumerate(F64_FIELDS)}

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


def links_msg(links: LinkSet, unix_ns: int) -> LinkGeometryArray:
    msg = LinkGeometryArray()
    msg.header.stamp = time_msg(unix_ns)
    msg.header.frame_id = EARTH_FRAME
    cols = [a.tolist() for a in (links.kind, links.range_m, links.range_rate_mps,
                                 links.elevation_rad, links.azimuth_rad, links.visible,
                                 links.light_time_s, links.eta_diffraction,
                                 links.eta_atmosphere, links.eta_detector, links.eta_total)]
    msg.links = [
        LinkGeometry(link_id=lid, end_a=a, end_b=b, kind=kind, range_m=r, range_rate_mps=rr,
                     elevation_rad=el, azimuth_rad=az, visible=vis, light_time_s=lt,
                     eta_diffraction=fs, eta_atmosphere=atm, eta_detector=det, eta_total=tot)
        for lid, a, b, kind, r, rr, el, az, vis, lt, fs, atm, det, tot
        in zip(links.link_ids, links.end_a, links.end_b, *cols)]
    return msg


#: The columns of a LinkSample after its stamp and visibility, in its order.
_SAMPLE_F64 = [_F64[f] for f in ("range_m", "range_rate_mps", "elevation_rad", "light_time_s",
                                 "eta_total")]


def samples_from_columns(cols, refuse=None, satellites=None) -> tuple[int, SampleColumns]:
    """:func:`samples_from_msg` of a LinkGeometryArray read as
    :class:`~.geometry_cdr.GeometryColumns` (the same samples, refusals and words, as a
    :class:`SampleColumns`: a mapping made of the columns); the id checks, the rows kept and
    their satellites are remembered per layout of the message's strings."""
    memo = cols.layout.memo if cols.layout is not None else {}
    key = (cols.kind.tobytes(), refuse is None,
           None if satellites is None else frozenset(satellites))
    if key not in memo:         # the links kept, their rows and satellites: once per layout
        ground = np.flatnonzero(cols.kind == KIND_SPACE_GROUND).tolist()
        keep, bad = ([], []) if refuse is not None else (ground, [])
        for i in (ground if refuse is not None else ()):
            why = link_problem(cols.link_ids[i], cols.end_a[i], cols.end_b[i], satellites)
            (bad if why else keep).append(why or i)
        index = {cols.link_ids[i]: row for row, i in enumerate(keep)}
        memo[key] = keep, bad, index, sorted({g.split("__")[0] for g in index})
    keep, bad, index, sats = memo[key]
    stamp = cols.stamp_ns
    out = SampleColumns(stamp, index, cols.visible[keep],
                        cols.values[keep][:, _SAMPLE_F64], sats)
    if bad:
        refuse("geometry", f"{len(bad)} link(s) left out, e.g. {bad[0]}")
    return stamp, out


def samples_from_msg(msg, refuse=None, satellites=None) -> tuple[int, dict]:
    """``(stamp_ns, {link_id: LinkSample})`` of a LinkGeometryArray (space-ground links only).

    With ``refuse``, links whose ids cannot be used (:func:`~...core.graph.inputs.link_problem`,
    against the configured ``satellites`` when given) are refused, one line per message, and
    left out."""
    stamp = time_ns(msg.header.stamp)
    out = {}
    bad = []
    for g in msg.links:
        if g.kind != KIND_SPACE_GROUND:
            continue
        if refuse is not None:
            why = link_problem(g.link_id, g.end_a, g.end_b, satellites)
            if why:
                bad.append(why)
                continue
        out[g.link_id] = LinkSample(stamp, bool(g.visible), g.range_m, g.range_rate_mps,
                                    g.elevation_rad, g.light_time_s, g.eta_total)
    if bad:
        refuse("geometry", f"{len(bad)} link(s) left out, e.g. {bad[0]}")
    return stamp, out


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
