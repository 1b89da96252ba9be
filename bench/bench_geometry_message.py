"""Benchmark: one LinkGeometryArray of a config's geometry, as the graph builds and reads it.

    python bench/bench_geometry_message.py [config/walker_1000.yaml]

One sample (60 sim s after start) of the config's links (walker_1000: 1000 satellites x 100
stations = 100 000 links), then the best of 5 runs, ms, of: building the message
(``links_msg``, the ephemeris), rclpy's ``serialize_message`` (what its publish does),
``deserialize_message`` (a subscription's take), and the link emulator's read of the bytes
(``GeometryReader.read``: deserialise, columns, link samples; ids checked at the first only).
Numbers are printed, never judged.
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from bellshadow_msgs.msg import LinkGeometryArray  # noqa: E402
from bellshadow_ros.core.config import load_config  # noqa: E402
from bellshadow_ros.core.graph.ephemeris import EphemerisModel  # noqa: E402
from bellshadow_ros.nodes.common.convert import GeometryReader, links_msg  # noqa: E402


def best_ms(fn, n=5):
    """Best wall time of ``n`` calls of ``fn``, ms, and its last result."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times) * 1e3, out


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config",
        "walker_1000.yaml")
    model = EphemerisModel.from_config(load_config(path))
    _, links = model.at_unix_ns(model.start_unix_ns + 60 * 10**9)
    print(f"{os.path.basename(path)}: {len(links):,} links, {int(links.visible.sum()):,} visible")
    t_build, msg = best_ms(lambda: links_msg(links, model.start_unix_ns))
    t_ser, data = best_ms(lambda: serialize_message(msg))
    t_de, _ = best_ms(lambda: deserialize_message(data, LinkGeometryArray))
    sats = set(links.end_a)
    t_first, _ = best_ms(lambda: GeometryReader().read(data, print, sats), 1)
    reader = GeometryReader()
    reader.read(data, print, sats)
    t_read, _ = best_ms(lambda: reader.read(data, print, sats))
    print(f"build {t_build:.1f} ms, serialize_message {t_ser:.1f} ms, deserialize_message "
          f"{t_de:.1f} ms ({len(data):,} bytes); the emulator's read {t_read:.1f} ms "
          f"({t_first:.1f} ms the first, its ids checked)")


if __name__ == "__main__":
    main()
