"""Benchmark: link geometries per second, 100-satellite Walker constellation x 50 stations.

    python bench/bench_ephemeris.py

Prints the rate of the core (SGP4 over all satellites, ECEF rotation, geometry, visibility
and transmittance of every satellite-station pair) and, when bellshadow_msgs is built, of
building, serialising and reading the LinkGeometryArray message the node publishes (one
column per field).
"""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bellshadow_ros.core.earth.orbits import Constellation, timescale, walker  # noqa: E402
from bellshadow_ros.core.earth.stations import GroundStation, StationRegistry  # noqa: E402
from bellshadow_ros.core.graph.links import LinkModel  # noqa: E402
from bellshadow_ros.core.physics.channel import Hardware  # noqa: E402


def main():
    sats = walker("delta", 100, 10, 1, 550e3, 53.0, "2026-06-21T00:00:00Z")
    rng = np.random.default_rng(1)
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, 50)))
    lon = rng.uniform(-180, 180, 50)
    registry = StationRegistry(GroundStation(f"gs_{k:02d}", float(lat[k]), float(lon[k]))
                               for k in range(50))
    constellation = Constellation(sats)
    model = LinkModel(Hardware())
    ts = timescale()
    n_pairs = len(sats) * len(registry)

    n_instants = 200
    times = [ts.utc(2026, 6, 21, 0, 0, float(k)) for k in range(n_instants)]
    model.compute(constellation.at(times[0]), registry)  # warm-up
    t0 = time.perf_counter()
    for t in times:
        links = model.compute(constellation.at(t), registry)
    dt = time.perf_counter() - t0
    print(f"core, one instant at a time: {n_instants * n_pairs / dt:,.0f} link geometries/s "
          f"({dt / n_instants * 1e3:.2f} ms per instant of {n_pairs} links, "
          f"{links.visible.sum()} visible)")

    t_all = ts.utc(2026, 6, 21, 0, 0, np.arange(600.0))
    t0 = time.perf_counter()
    state = constellation.at(t_all)
    dt_prop = time.perf_counter() - t0
    print(f"SGP4 + ITRS batch over 600 instants: {600 * len(sats) / dt_prop:,.0f} "
          f"satellite states/s")

    try:
        from bellshadow_ros.nodes.common.convert import links_msg
    except ImportError as e:  # messages not built
        print(f"message building skipped: {e}")
        return
    t0 = time.perf_counter()
    for _ in range(20):
        links_msg(links, 0)
    dt = time.perf_counter() - t0
    print(f"LinkGeometryArray message building: {20 * n_pairs / dt:,.0f} links/s "
          f"({dt / 20 * 1e3:.1f} ms per message of {n_pairs} links)")
    from rclpy.serialization import deserialize_message, serialize_message

    from bellshadow_msgs.msg import LinkGeometryArray
    from bellshadow_ros.nodes.common.convert import GeometryReader
    msg = links_msg(links, 0)
    t0 = time.perf_counter()
    for _ in range(20):
        data = serialize_message(msg)
    dt = time.perf_counter() - t0
    print(f"  and serialising it (rclpy, as the node's publish does): {dt / 20 * 1e3:.2f} ms "
          f"per message ({len(data):,} bytes)")
    t0 = time.perf_counter()
    for _ in range(20):
        deserialize_message(data, LinkGeometryArray)
    dt = time.perf_counter() - t0
    print(f"  deserialising it (rclpy): {dt / 20 * 1e3:.2f} ms per message")
    reader, sats = GeometryReader(), set(links.end_a)
    reader.read(data, print, sats)
    t0 = time.perf_counter()
    for _ in range(20):
        reader.read(data, print, sats)
    dt = time.perf_counter() - t0
    print(f"  and read as the link emulator does (deserialise, columns, link samples): "
          f"{dt / 20 * 1e3:.2f} ms per message")
    del state


if __name__ == "__main__":
    main()
