"""bellshadow_station: the kit a ground station needs to join a running bellshadow graph.

It depends on rclpy, numpy and the graph's messages (``bellshadow_msgs``) only, never on
``bellshadow_ros``: a station team installs the messages and this package, nothing else.

Quick start (a node that registers, publishes its end's clicks and reads its verdicts)::

    import rclpy
    from bellshadow_station import Station, StationInfo

    rclpy.init()
    node = rclpy.create_node("my_station", parameter_overrides=[SIM_TIME])
    station = Station(node, StationInfo("philly", 39.9526, -75.1652, height_m=0.0,
        telescope_radius_m=0.6, detector_efficiency=0.5, background_rate_hz=1e4,
        dark_count_rate_hz=100.0, elevation_mask_deg=0.0, setting_angles_deg=(0, 45, -22.5, 22.5)))
    schedule = station.fetch_schedule()        # window k: [epoch + k t_acq, epoch + (k+1) t_acq)
    for link_id in station.link_ids(station.satellites()):
        station.watch_verdicts(link_id, lambda m: print(m.link_id, m.s_mean, m.passed))
    station.join()                             # the graph now takes your end's clicks from you
    # per window k of a visible link: station.publish_clicks(link_id, k, times_ps, setting, ...)
    station.leave()

``SIM_TIME`` is :data:`SIM_TIME` (the node follows the graph's ``/clock``). The full example is
``examples/ground_station_client.py``; the page is ``docs/station.md``.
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
    Station,
    StationInfo,
    WindowSchedule,
    link_id,
    namespace_args,
    topic_bell,
    topic_clicks,
    topic_emulated_clicks,
    utc_to_unix_ns,
)

__all__ = ["LATCHED", "RELIABLE", "SERVICE_REGISTER", "SIM_TIME", "STREAM", "TOPIC_BELL_TESTS",
           "TOPIC_EPHEMERIS", "TOPIC_LINK_GEOMETRY", "Station", "StationInfo", "WindowSchedule",
           "link_id", "namespace_args", "topic_bell", "topic_clicks", "topic_emulated_clicks",
           "utc_to_unix_ns"]
