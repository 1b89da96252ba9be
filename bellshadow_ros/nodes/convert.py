"""Conversions between core objects and bellshadow_msgs messages (no physics here)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg

from bellshadow_msgs.msg import (Ephemeris, GroundStation as GroundStationMsg,
                                 GroundStationArray, LinkGeometry, LinkGeometryArray,
                                 SatelliteState)

from ..core.links import LinkSet
from ..core.orbits import ConstellationState
from ..core.stations import GroundStation, station_from_dict

#: REP-105 name of the Earth-fixed frame (ECEF).
EARTH_FRAME = "earth"


def time_msg(unix_ns: int) -> TimeMsg:
    """builtin_interfaces/Time from integer nanoseconds since the Unix epoch."""
    return TimeMsg(sec=int(unix_ns // 1_000_000_000), nanosec=int(unix_ns % 1_000_000_000))


def time_ns(stamp: TimeMsg) -> int:
    """Integer nanoseconds since the Unix epoch of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def station_to_msg(st: GroundStation) -> GroundStationMsg:
    return GroundStationMsg(
        id=st.id, latitude_deg=st.latitude_deg, longitude_deg=st.longitude_deg,
        height_m=st.height_m, telescope_radius_m=st.telescope_radius_m,
        detector_efficiency=st.detector_efficiency, background_rate_hz=st.background_rate_hz,
        dark_count_rate_hz=st.dark_count_rate_hz, elevation_mask_deg=st.elevation_mask_deg,
        setting_angles_deg=[float(a) for a in st.setting_angles_deg],
        setting_probabilities=[float(p) for p in st.setting_probabilities],
        hardware_in_the_loop=st.hardware_in_the_loop)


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
        "hardware_in_the_loop": msg.hardware_in_the_loop})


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

