"""bellshadow_station: the kit a ground station needs to join a running bellshadow graph.

It depends on rclpy, numpy and the graph's messages (``bellshadow_msgs``) only, never on
``bellshadow_ros``: a station team installs the messages and this package, nothing else.

Quick start (register, read the verdicts, publish your end's clicks, leave)::

    import rclpy
    from bellshadow_station import SIM_TIME, Station, StationInfo
    rclpy.init()
    node = rclpy.create_node("philly_tagger", parameter_overrides=[SIM_TIME])  # graph's clock
    station = Station(node, StationInfo("philly", 39.9526, -75.1652, 0.0, 0.6, 0.5, 1e4, 100.0,
                                        0.0, (0.0, 45.0, -22.5, 22.5)))
    schedule = station.fetch_schedule()    # window k: [epoch + k t_acq, epoch + (k+1) t_acq)
    links = station.link_ids(station.satellites())   # <sat>__philly, one per satellite
    station.watch_station_verdicts(lambda m: print(m.link_id, m.s_mean, m.passed))
    station.join()  # then per recorded window k of a link: station.publish_clicks(link, k, ...)
    station.leave()

:class:`StationInfo`'s fields, in order: id, latitude_deg, longitude_deg, height_m,
telescope_radius_m, detector_efficiency, background_rate_hz, dark_count_rate_hz,
elevation_mask_deg, setting_angles_deg.  The full example is ``examples/ground_station_client.py``;
the page is ``docs/station.md``.
"""

from .client import (
    LATCHED,
    RELIABLE,
    SERVICE_REGISTER,
    SIM_TIME,
    STREAM,
    TOPIC_BELL_TESTS,
    TOPIC_EPHEMERIS,
    TOPIC_LINK_GEOMETRY,
    VERDICTS,
    Station,
    StationInfo,
    WindowSchedule,
    link_id,
    namespace_args,
    station_rows,
    topic_bell,
    topic_clicks,
    topic_emulated_clicks,
    topic_station_bell,
    topic_station_clicks,
    topic_station_passes,
    utc_to_unix_ns,
)

__all__ = ["LATCHED", "RELIABLE", "SERVICE_REGISTER", "SIM_TIME", "STREAM", "TOPIC_BELL_TESTS",
           "TOPIC_EPHEMERIS", "TOPIC_LINK_GEOMETRY", "VERDICTS", "Station", "StationInfo",
           "WindowSchedule",
           "link_id", "namespace_args", "station_rows", "topic_bell", "topic_clicks",
           "topic_emulated_clicks",
           "topic_station_bell", "topic_station_clicks", "topic_station_passes",
           "utc_to_unix_ns"]
