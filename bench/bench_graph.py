"""Benchmark: real-time factor of the live link graph, every node in its own process.

    python bench/bench_graph.py [--wall-s 20] [--click-only]

1. Click mode, one link (satellite overhead New York City, R = 1e7 pairs/s, paper hardware,
   continuous acquisition: every window of sim time is emulated), through
   link_emulator -> coincidence -> bell_test, for t_acq = 1 ms (one message a window, and
   link_emulator.click_batch_windows = 20: 20 windows a DetectorClicksBatch /
   CoincidenceCountsBatch) and 10 ms.
2. Count mode, the paper's 10-satellite 500 km polar ring with 20 stations, one Bell test
   (n_runs = 30 windows of 1 ms) per link every 10 sim s.

The ephemeris runs at a fixed time scale (6x for 1., and 2.5x for the batched 1 ms case: a
clock above the target, which the graph must follow with no window lost; 200x and 300x for
2.); the real-time
factor is the sim time of the windows bell_test has received, per wall second, between two of
its /diagnostics reports (taken after a warm-up): above that scale only while bell_test
catches up a lag (printed at both ends), below it when the graph cannot follow. Each figure
is printed beside its target (issue 12: click mode at 1 ms >= 2x, count mode >= 200x), with
the windows the graph did not emulate. Prints numbers; never passes or fails.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "test"))

from bellshadow_ros.core.procs import session_domain_id  # noqa: E402

os.environ["ROS_DOMAIN_ID"] = session_domain_id()
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosproc import NodeProcess, spin_until  # noqa: E402

HW_STATIONS = {"background_rate_hz": 1e4, "dark_count_rate_hz": 100.0,
               "setting_angles_deg": [0.0, 45.0, -22.5, 22.5]}
RING_STATIONS = [
    ("nyc", 40.71, -74.01), ("washington_dc", 38.91, -77.04), ("boston", 42.36, -71.06),
    ("london", 51.51, -0.13), ("paris", 48.86, 2.35), ("madrid", 40.42, -3.70),
    ("rome", 41.90, 12.50), ("berlin", 52.52, 13.40), ("moscow", 55.76, 37.62),
    ("cairo", 30.04, 31.24), ("nairobi", -1.29, 36.82), ("cape_town", -33.92, 18.42),
    ("mumbai", 19.08, 72.88), ("singapore", 1.35, 103.82), ("beijing", 39.90, 116.41),
    ("tokyo", 35.68, 139.65), ("sydney", -33.87, 151.21), ("santiago", -33.45, -70.67),
    ("sao_paulo", -23.55, -46.63), ("mexico_city", 19.43, -99.13)]


def click_config(t_acq_s, time_scale, batch_windows=1):
    return {
        "seed": 1,
        # the ring passes overhead NYC ~480 s after 00:00; start before zenith
        "time": {"start_utc": "2026-06-21T00:06:40Z", "time_scale": time_scale},
        "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 1,
                                         "raan_deg": 197.0, "phase_deg": 12.2,
                                         "epoch_utc": "2026-06-21T00:00:00Z"}]},
        "hardware": {"source_rate_hz": 1e7},
        "station_defaults": HW_STATIONS,
        "ground_stations": [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006}],
        "bell": {"t_acq_s": t_acq_s, "n_runs": 30},
        "link_emulator": {"click_links": ["ring_00__nyc"], "test_period_s": 0.0,
                          "click_batch_windows": batch_windows},
    }


def ring_config(time_scale):
    return {
        "seed": 1,
        # clock_rate_hz 100: the ephemeris may publish 4 samples a tick, 400 a wall second
        "time": {"start_utc": "2026-06-21T00:00:00Z", "time_scale": time_scale,
                 "clock_rate_hz": 100.0},
        "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 10,
                                         "altitude_m": 500e3}]},
        "station_defaults": HW_STATIONS,
        "ground_stations": [{"id": s, "latitude_deg": la, "longitude_deg": lo}
                            for s, la, lo in RING_STATIONS],
        "bell": {"t_acq_s": 1e-3, "n_runs": 30},
        "link_emulator": {"test_period_s": 10.0},
    }


def topic_endpoints(node) -> tuple[int, int, int, int]:
    """``(topics, publishers, subscriptions, per-link topics)`` of the graph's nodes, the
    probe's own endpoints left out: the DDS endpoints topics cost (issue 23 wants them
    O(nodes + shards + stations), not O(links))."""
    def others(infos):
        return sum(1 for i in infos if i.node_name != node.get_name())
    topics = [t for t, _ in node.get_topic_names_and_types()]
    pubs = sum(others(node.get_publishers_info_by_topic(t)) for t in topics)
    subs = sum(others(node.get_subscriptions_info_by_topic(t)) for t in topics)
    per_link = sum(1 for t in topics if t.startswith("/links/") and t.count("/") >= 3)
    return len(topics), pubs, subs, per_link


def measure(name, cfg, nodes, wall_s, warmup_s=6.0):
    """Run the graph for ``wall_s`` after a warm-up; print and return the real-time factor."""
    t_acq = cfg["bell"]["t_acq_s"]
    # the graph is these nodes and the ephemeris: its start gate waits for them, no other
    cfg = dict(cfg, launch={"nodes": ["ephemeris", *nodes]})
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "bench.yaml")
        with open(path, "w") as f:
            yaml.safe_dump(cfg, f)
        procs = {n: NodeProcess(n, path) for n in nodes}
        node = Node("bench_probe")
        diags = {"bell_test": [], "link_emulator": [], "ephemeris": []}

        def on_diag(msg):
            for st in msg.status:
                who = st.name.split(":")[0]
                if who in diags:
                    diags[who].append((time.monotonic(), {kv.key: kv.value for kv in st.values}))
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        try:
            for p in procs.values():
                p.wait_for_output("t_acq", 30.0)
            time.sleep(1.0)
            procs["ephemeris"] = NodeProcess("ephemeris", path)
            spin_until(node, lambda: False, warmup_s)
            n0 = len(diags["bell_test"])
            spin_until(node, lambda: False, wall_s)
            endpoints = topic_endpoints(node)
        finally:
            node.destroy_node()
            for p in procs.values():
                p.stop()
    bt = [(t, v) for t, v in diags["bell_test"][n0:] if v.get("last_window_end_s", "nan") != "nan"]
    if len(bt) < 2 or not diags["link_emulator"]:
        print(f"{name}: no windows reached bell_test")
        return None
    (t0, v0), (t1, v1) = bt[0], bt[-1]
    dt = t1 - t0
    windows = int(v1.get("windows_received", 0)) - int(v0.get("windows_received", 0))
    progress = (float(v1["last_window_end_s"]) - float(v0["last_window_end_s"])) / dt
    emu = diags["link_emulator"][-1][1]
    eph = diags["ephemeris"][-1][1] if diags["ephemeris"] else {}
    skipped = int(emu.get("windows_without_geometry", 0))
    continuous = cfg["link_emulator"]["test_period_s"] == 0
    # continuous acquisition: every window of sim time is a run, so windows * t_acq is sim time
    rtf = windows * t_acq / dt if continuous else progress
    lost = int(float(v1.get("windows_lost_total") or 0))
    # a real-time factor counts only when every window of the sim time was emulated
    counts = "" if not (skipped or lost) else \
        f" (does not count: {skipped + lost} windows not emulated or lost)"
    print(f"{name}: real-time factor {rtf:.1f}x{counts}  [{windows} link-windows in {dt:.1f} "
          f"wall s = {windows / dt:.0f}/s; bell_test lag "
          f"{float(v0['lag_behind_sim_time_s']):.1f} -> "
          f"{float(v1['lag_behind_sim_time_s']):.1f} sim s; "
          f"windows lost {v1.get('windows_lost_total')}, not emulated for lack of geometry "
          f"{skipped} (geometry gaps {emu.get('geometry_gaps', 0)}, ephemeris skipped "
          f"{eph.get('skipped_publications', '?')} publications); the ephemeris runs at "
          f"{cfg['time']['time_scale']:g}x: a lag that shrinks adds to the figure; "
          f"{endpoints[0]} topics ({endpoints[3]} per link), {endpoints[1]} publishers and "
          f"{endpoints[2]} subscriptions]", flush=True)
    return rtf


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--wall-s", type=float, default=15.0)
    ap.add_argument("--click-only", action="store_true", help="figure 1 only")
    args = ap.parse_args()
    rclpy.init()
    try:
        nodes = ["link_emulator", "coincidence", "bell_test"]
        # at 6x the graph's throughput; at 2.5x whether it follows a clock above the target
        # with its lag flat and no window lost
        for t_acq, batch, scale, target in ((1e-3, 1, 6.0, " (target >= 2x)"),
                                            (1e-3, 20, 6.0, " (target >= 2x)"),
                                            (1e-3, 20, 2.5, " (target: follows 2x, 0 lost)"),
                                            (1e-2, 1, 6.0, "")):
            per = f", {batch} windows a message" if batch > 1 else ""
            measure(f"click mode, 1 link, R = 1e7 /s, t_acq {t_acq * 1e3:g} ms{per}, "
                    f"ephemeris at {scale:g}x{target}",
                    click_config(t_acq, scale, batch), nodes, args.wall_s)
        for scale in (() if args.click_only else (200.0, 300.0)):
            measure(f"count mode, 10-satellite 500 km polar ring x 20 stations, a test per link "
                    f"per 10 sim s, ephemeris at {scale:g}x (target >= 200x)",
                    ring_config(scale), ["link_emulator", "bell_test"], args.wall_s)
    finally:
        rclpy.shutdown()


if __name__ == "__main__":
    main()
