"""The serialised LinkGeometryArray of nodes/common/geometry_cdr.py against rclpy's own."""

import numpy as np
import pytest

pytest.importorskip("bellshadow_msgs")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from bellshadow_msgs.msg import LinkGeometryArray  # noqa: E402
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring  # noqa: E402
from bellshadow_ros.core.earth.stations import GroundStation, StationRegistry  # noqa: E402
from bellshadow_ros.core.earth.time import skyfield_time, utc_to_unix_ns  # noqa: E402
from bellshadow_ros.core.graph.links import LinkModel  # noqa: E402
from bellshadow_ros.core.physics.channel import Hardware  # noqa: E402
from bellshadow_ros.nodes.common.convert import (  # noqa: E402
    links_msg,
    samples_from_columns,
    samples_from_msg,
)
from bellshadow_ros.nodes.common.geometry_cdr import (  # noqa: E402
    F64_FIELDS,
    GeometryDecoder,
    GeometryEncoder,
)

T0 = utc_to_unix_ns("2026-06-21T00:08:00Z", "t")


def link_set(n_sat=3, stations=("nyc", "boston", "a_very_long_station_name_x"), t_ns=T0,
             space_links=True):
    sats = polar_ring(n_sat, 500e3, "2026-06-21T00:00:00Z", 90.0, 197.0, 12.2)
    reg = StationRegistry(GroundStation(s, 40.0 + k, -74.0 + 3 * k)
                          for k, s in enumerate(stations))
    state = Constellation(sats).at(skyfield_time(t_ns))
    return LinkModel(Hardware(), space_links=space_links).compute(state, reg)


def test_the_encoded_bytes_are_the_message_rclpy_would_publish():
    links = link_set()
    enc = GeometryEncoder()
    for t in (T0, T0 + 1, T0 + 10**9 + 7):
        data = enc.encode(links, t, "earth")
        assert deserialize_message(data, LinkGeometryArray) == links_msg(links, t)
        assert len(data) == len(serialize_message(links_msg(links, t)))
    # another link set (a station left, other satellites): a new layout
    fewer = link_set(2, ("nyc",), space_links=False)
    assert deserialize_message(enc.encode(fewer, T0, "earth"),
                               LinkGeometryArray) == links_msg(fewer, T0)
    empty = fewer.subset(np.zeros(len(fewer), bool))
    assert deserialize_message(enc.encode(empty, T0, "earth"),
                               LinkGeometryArray) == links_msg(empty, T0)


def test_rclpys_bytes_decode_to_the_same_columns_and_samples():
    dec = GeometryDecoder()
    for links in (link_set(), link_set(2, ("nyc",)), link_set(t_ns=T0 + 5 * 10**9)):
        msg = links_msg(links, T0 + 3)
        cols = dec.decode(serialize_message(msg))
        assert cols.stamp_ns == T0 + 3 and cols.frame_id == "earth"
        assert (cols.link_ids, cols.end_a, cols.end_b) == (links.link_ids, links.end_a,
                                                           links.end_b)
        for i, name in enumerate(F64_FIELDS):
            np.testing.assert_array_equal(cols.values[:, i], getattr(links, name), err_msg=name)
        np.testing.assert_array_equal(cols.visible, links.visible)
        np.testing.assert_array_equal(cols.kind, links.kind)
        sats = set(links.end_a)
        assert samples_from_columns(cols) == samples_from_msg(msg)
        assert samples_from_columns(cols, print, sats) == samples_from_msg(msg, print, sats)


def test_refusals_are_those_of_the_message_path_and_remembered_per_layout():
    links = link_set()
    msg = links_msg(links, T0)
    msg.links[0].end_a = "not an id"
    data = serialize_message(msg)
    got, want = [], []
    cols = GeometryDecoder().decode(data)
    for _ in range(2):
        assert samples_from_columns(cols, lambda *a: got.append(a), {"ring_00", "ring_01"}) \
            == samples_from_msg(msg, lambda *a: want.append(a), {"ring_00", "ring_01"})
    assert got == want and len(got) == 2


@pytest.mark.parametrize("cut", [0, 3, 13, 40, -9])
def test_malformed_bytes_raise_value_error(cut):
    data = serialize_message(links_msg(link_set(), T0))
    dec = GeometryDecoder()
    with pytest.raises(ValueError):
        dec.decode(data[:cut] if cut else b"")
    broken = bytearray(data)
    broken[28:32] = (10**6).to_bytes(4, "little")       # the first link id's length
    with pytest.raises(ValueError):
        dec.decode(bytes(broken))
    broken = bytearray(data)
    broken[24:28] = (10**8).to_bytes(4, "little")       # the number of links
    with pytest.raises(ValueError):
        dec.decode(bytes(broken))
    assert dec.decode(data).link_ids == link_set().link_ids      # and it still reads good ones
