"""The columnar LinkGeometryArray: core geometry -> message columns -> back, exact; the
columns read as link samples; refusals of bad columns and bad bytes."""

import numpy as np
import pytest

pytest.importorskip("bellshadow_msgs")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from bellshadow_msgs.msg import LinkGeometry, LinkGeometryArray  # noqa: E402
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring  # noqa: E402
from bellshadow_ros.core.earth.stations import GroundStation, StationRegistry  # noqa: E402
from bellshadow_ros.core.earth.time import skyfield_time, utc_to_unix_ns  # noqa: E402
from bellshadow_ros.core.graph.inputs import column_lengths_problem  # noqa: E402
from bellshadow_ros.core.graph.link_state import LinkSample  # noqa: E402
from bellshadow_ros.core.graph.links import KIND_SPACE_GROUND, LinkModel  # noqa: E402
from bellshadow_ros.core.physics.channel import Hardware  # noqa: E402
from bellshadow_ros.nodes.common.convert import (  # noqa: E402
    F64_FIELDS,
    GEOMETRY_COLUMNS,
    GeometryReader,
    links_msg,
    links_msg_of_rows,
)
from bellshadow_station.client import station_rows  # noqa: E402

T0 = utc_to_unix_ns("2026-06-21T00:08:00Z", "t")


def link_set(n_sat=3, stations=("nyc", "boston", "a_very_long_station_name_x"), t_ns=T0,
             space_links=True):
    sats = polar_ring(n_sat, 500e3, "2026-06-21T00:00:00Z", 90.0, 197.0, 12.2)
    reg = StationRegistry(GroundStation(s, 40.0 + k, -74.0 + 3 * k)
                          for k, s in enumerate(stations))
    state = Constellation(sats).at(skyfield_time(t_ns))
    return LinkModel(Hardware(), space_links=space_links).compute(state, reg)


def refusals():
    got = []
    return got, lambda what, why: got.append((what, why))


def test_the_columns_are_the_link_set_bit_for_bit_through_the_wire():
    links = link_set()
    assert set(links.kind) == {0, 1} and links.visible.any() and not links.visible.all()
    assert set(GEOMETRY_COLUMNS) == set(LinkGeometryArray.get_fields_and_field_types()) - {
        "header", "satellite_ids"} == set(LinkGeometry.get_fields_and_field_types())
    for t in (T0, T0 + 1, T0 + 10**9 + 7):
        msg = deserialize_message(serialize_message(links_msg(links, t)), LinkGeometryArray)
        assert msg == links_msg(links, t)
        assert (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, msg.header.frame_id) \
            == (t, "earth")
        assert (msg.link_id, msg.end_a, msg.end_b) == (links.link_ids, links.end_a, links.end_b)
        np.testing.assert_array_equal(np.frombuffer(msg.kind, np.uint8), links.kind)
        assert msg.visible == links.visible.tolist()
        for name in F64_FIELDS:          # the same float64 bits (nan compares equal too)
            got = np.frombuffer(getattr(msg, name), np.float64)
            assert got.tobytes() == np.asarray(getattr(links, name), np.float64).tobytes(), name
    empty = links.subset(np.zeros(len(links), bool))
    msg = deserialize_message(serialize_message(links_msg(empty, T0)), LinkGeometryArray)
    assert all(len(getattr(msg, name)) == 0 for name in GEOMETRY_COLUMNS)
    assert GeometryReader().read(msg, print)[1] == {}


def test_the_samples_are_the_ground_links_rows():
    links = link_set()
    sats = set(links.end_a)
    reader = GeometryReader()
    for _ in range(2):        # the second time from the memo of the same strings
        got, refuse = refusals()
        cols, samples = reader.read(serialize_message(links_msg(links, T0 + 3)), refuse, sats)
        assert got == []
        ground = np.flatnonzero(links.kind == KIND_SPACE_GROUND)
        assert list(samples) == [links.link_ids[i] for i in ground]
        assert samples.satellite_ids == sorted(sats)
        for i in ground:
            assert samples[links.link_ids[i]] == LinkSample(
                T0 + 3, bool(links.visible[i]), *(float(getattr(links, f)[i]) for f in (
                    "range_m", "range_rate_mps", "elevation_rad", "light_time_s",
                    "eta_total")))
        np.testing.assert_array_equal(cols.eta_total, links.eta_total)
    other = link_set(2, ("nyc",), t_ns=T0 + 5 * 10**9, space_links=False)   # other strings
    assert list(reader.read(links_msg(other, T0), print, sats)[1]) == other.link_ids


def test_a_sample_of_the_visible_rows_covers_its_listed_satellites():
    """The ephemeris' default sample (ephemeris.geometry_rows "visible"): only the visible
    rows, and the satellites covered listed, so that a satellite with no link up stays in
    the plan; a listed id that is no id or not configured is left out with its reason."""
    links = link_set(4, ("nyc",), space_links=False)
    assert links.visible.any() and not links.visible.all()
    listed = sorted(set(links.end_a))
    msg = links_msg(links.subset(links.visible), T0, listed + ["not an id", "ring_77"])
    reader = GeometryReader()
    for _ in range(2):
        got, refuse = refusals()
        _, samples = reader.read(serialize_message(msg), refuse, set(listed))
        assert list(samples) == [g for g, v in zip(links.link_ids, links.visible) if v]
        assert samples.satellite_ids == listed and len(listed) > len(samples)
        assert got == [("geometry", "2 satellite(s) left out, e.g. satellite_ids: 'not an id' "
                                    "is not an id (letters, digits and _, starting with a "
                                    "letter)")]
    # a sample that lists no satellite covers those its rows name (a hand-made message)
    assert reader.samples(reader.read(links_msg(links, T0), print)[0]).satellite_ids == listed


def test_bad_ids_are_left_out_with_a_reason_each_message():
    links = link_set()
    msg = links_msg(links, T0)
    msg.end_a[0] = "not an id"
    reader = GeometryReader()
    for _ in range(2):
        got, refuse = refusals()
        _, samples = reader.read(serialize_message(msg), refuse, {"ring_00", "ring_01"})
        assert msg.link_id[0] not in samples and msg.link_id[1] in samples
        assert got == [("geometry", "4 link(s) left out, e.g. end_a 'not an id' is not an id "
                                    "(letters, digits and _, starting with a letter)")]


def test_columns_of_different_lengths_are_refused_naming_the_column():
    assert column_lengths_problem([("link_id", 4), ("end_a", 4), ("range_m", 3)]) \
        == "range_m has 3 entries, link_id has 4"
    assert column_lengths_problem([("link_id", 2), ("end_a", 2)]) == ""
    rows = [LinkGeometry(link_id=f"ring_0{k}__nyc", end_a=f"ring_0{k}", end_b="nyc",
                         range_m=6e5, visible=True, eta_total=0.01) for k in range(4)]
    for name in GEOMETRY_COLUMNS[1:]:
        msg = links_msg_of_rows(rows, T0)
        setattr(msg, name, getattr(msg, name)[:3])
        got, refuse = refusals()
        assert GeometryReader().read(serialize_message(msg), refuse) is None
        assert got == [("geometry", f"columns of different lengths: {name} has 3 entries, "
                                    "link_id has 4")]
        assert station_rows(msg, "nyc") == {}
    msg = links_msg_of_rows(rows, T0)
    assert list(GeometryReader().read(msg, print)[1]) == [g.link_id for g in rows]
    assert station_rows(msg, "nyc") == {g.link_id: g for g in rows}
    assert station_rows(msg, "boston") == {}


@pytest.mark.parametrize("cut", [0, 3, 13, 40, -9])
def test_bytes_that_are_no_message_are_refused(cut):
    data = serialize_message(links_msg(link_set(), T0))
    reader = GeometryReader()
    broken = [data[:cut]]
    # the frame id's length, satellite_ids' count, link_id's count
    for at, value in ((12, 10**6), (24, 10**8), (28, 10**8)):
        b = bytearray(data)
        b[at:at + 4] = value.to_bytes(4, "little")
        broken.append(bytes(b))
    for b in broken:
        got, refuse = refusals()
        assert reader.read(b, refuse) is None
        assert len(got) == 1 and got[0][1].startswith("not a LinkGeometryArray: "), got
    b = bytearray(data)
    b[36] = 0xFF          # the first link id, not UTF-8: read with U+FFFD, that link left out
    got, refuse = refusals()
    assert "ring_00__nyc" not in reader.read(bytes(b), refuse)[1]
    assert got == [("geometry", "1 link(s) left out, e.g. link_id '\ufffding_00__nyc' is not "
                                "ring_00__nyc")]
    assert list(reader.read(data, print)[1])          # and it still reads good ones
