"""What bell_test plans its links from: the config's stations from the start, and the
/ground_stations message for the registered ones, asked for again when its latched message
does not come (a late-joining reader of Fast DDS misses it now and then, eProsima/Fast-DDS#3822).

bell_test runs in its own process; a node of this process takes the ephemeris's name (the
source of both inputs) and publishes an ephemeris of the configured satellite, and later its
latched /ground_stations."""

from __future__ import annotations

import pytest
from linkgraph import write_config
from rclpy.node import Node
from rosproc import NodeProcess, spin_until, start_probe, stop_probe

from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.earth.stations import station_from_dict
from bellshadow_ros.core.earth.time import utc_to_unix_ns
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common.convert import stations_msg
from bellshadow_ros.nodes.common.sources import LATCHED_AGAIN_S


@pytest.fixture(scope="module")
def bell_test_alone(tmp_path_factory):
    """bell_test in its own process, and this process's node named as the ephemeris. The
    tests share it, in order: the first publishes no /ground_stations at all."""
    path = write_config(tmp_path_factory.mktemp("planning"),
                        launch={"nodes": ["ephemeris", "bell_test"]})
    proc = NodeProcess("bell_test", path)
    probe = start_probe("planning_inputs_probe")
    ephemeris = Node("ephemeris")      # the inputs' source's name, in this process
    try:
        assert proc.wait_for_output("n_runs ", 60.0), proc.output()
        yield proc, probe, ephemeris, load_config(path)
    finally:
        ephemeris.destroy_node()
        stop_probe(probe)
        proc.stop()


def ephemeris_of(cfg):
    """An ephemeris of the configured satellite at the config's start (planning reads only
    the ids)."""
    from bellshadow_msgs.msg import Ephemeris, SatelliteState
    msg = Ephemeris(satellites=[SatelliteState(id="ring_00")])
    msg.header.stamp.sec = utc_to_unix_ns(cfg["time"]["start_utc"]) // 10**9
    return msg


def test_the_configured_stations_are_planned_before_any_ground_stations_message(
        bell_test_alone):
    """No /ground_stations at all: the ephemeris's satellites and the config's station give
    the link."""
    from bellshadow_msgs.msg import Ephemeris
    proc, probe, ephemeris, cfg = bell_test_alone
    pub = ephemeris.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)

    def planned():
        pub.publish(ephemeris_of(cfg))
        return "link ring_00__nyc (" in proc.output()
    assert spin_until(ephemeris, planned, 60.0), proc.output()[-3000:]
    assert "refused" not in proc.output(), proc.output()[-3000:]


def test_a_latched_stream_not_heard_is_subscribed_anew_until_its_message_comes(
        bell_test_alone):
    """/ground_stations's writer matched and nothing came (as when the late joiner's delivery
    is lost): bell_test subscribes anew; the message, once published, plans the station it
    adds (a registered one, not in the config)."""
    from bellshadow_msgs.msg import Ephemeris, GroundStationArray
    proc, probe, ephemeris, cfg = bell_test_alone
    eph = ephemeris.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE)
    stations = ephemeris.create_publisher(GroundStationArray, common.TOPIC_GROUND_STATIONS,
                                          common.LATCHED)
    anew = "/ground_stations: its latched message had not come"

    def asked_again():
        eph.publish(ephemeris_of(cfg))
        return anew in proc.output()
    assert spin_until(ephemeris, asked_again, 10 * LATCHED_AGAIN_S + 60.0), \
        proc.output()[-3000:]
    assert proc.output().count(anew) == 1, proc.output()[-3000:]     # logged once
    nyc = cfg["ground_stations"][0]
    boston = dict(nyc, id="boston", latitude_deg=42.3601, longitude_deg=-71.0589)
    stations.publish(stations_msg([station_from_dict(d) for d in (nyc, boston)],
                                  utc_to_unix_ns(cfg["time"]["start_utc"])))

    def planned():
        eph.publish(ephemeris_of(cfg))
        return "link ring_00__boston (" in proc.output()
    assert spin_until(ephemeris, planned, 60.0), proc.output()[-3000:]
