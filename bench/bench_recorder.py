"""Benchmark: the Rerun recorder on the 10-satellite scenario (polar ring, 5 stations, shadows
of ~3000 cells per satellite).

    python bench/bench_recorder.py [--wall-s 20] [--time-scale 10]

1. The viz layer alone (SceneRecorder into an .rrd): messages logged per wall second and sim
   seconds per wall second when fed as fast as it takes them.
2. The rerun_recorder node in its own process, fed over ROS from this one at ``time_scale`` sim
   seconds per wall second (with /clock): its sustained log rate and its lag behind sim time
   (its /diagnostics: /clock minus the stamp of each message when handed to Rerun), then at
   5 x that time scale. (Flooding without pacing would only measure the KEEP_LAST depth-50
   QoS dropping messages, not the recorder.)

Per sim second: one Ephemeris, one LinkGeometryArray (50 links), one BellTestArray (the
visible links); every 10 sim s (env BENCH_SHADOW_PERIOD_S) one BellShadow per satellite.
Numbers are printed, never judged.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from bellshadow_ros.core.procs import session_domain_id  # noqa: E402

# One DDS domain on localhost: the exported ROS_DOMAIN_ID, or a random one of 1-101.
os.environ["ROS_DOMAIN_ID"] = session_domain_id()
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from bellshadow_ros.core.config import load_config  # noqa: E402
from bellshadow_ros.core.graph.ephemeris import EphemerisModel  # noqa: E402

STATIONS = [("nyc", 40.71, -74.01), ("london", 51.51, -0.13), ("tokyo", 35.68, 139.65),
            ("santiago", -33.45, -70.67), ("nairobi", -1.29, 36.82)]
SHADOW_PERIOD_S = int(os.environ.get("BENCH_SHADOW_PERIOD_S", "10"))
CELLS_TARGET = 3000


def scenario(tmp):
    cfg = {"time": {"start_utc": "2026-06-21T00:00:00Z"},
           "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": 10}]},
           "ground_stations": [{"id": i, "latitude_deg": la, "longitude_deg": lo}
                               for i, la, lo in STATIONS],
           "recorder": {"mode": "save", "rrd_path": os.path.join(tmp, "node.rrd")}}
    path = os.path.join(tmp, "bench.yaml")
    with open(path, "w") as f:
        yaml.safe_dump(cfg, f)
    return path, load_config(path)


def shadow_cells(lat0, lon0, step_deg=0.7, radius_deg=22.0):
    """Synthetic shadow: cells of a lat/lon grid within radius_deg of the sub-satellite point,
    S falling off with distance (about 3000 cells at these defaults)."""
    lat = np.arange(-90 + step_deg / 2, 90, step_deg)
    lon = np.arange(-180 + step_deg / 2, 180, step_deg)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    la, lo = la.ravel(), lo.ravel()
    r0, r = np.radians([lat0, lon0]), np.radians([la, lo])
    d = np.degrees(np.arccos(np.clip(np.sin(r0[0]) * np.sin(r[0]) + np.cos(r0[0]) * np.cos(r[0])
                                     * np.cos(r[1] - r0[1]), -1, 1)))
    m = d < radius_deg
    s = 2.8 - 0.04 * d[m]
    return la[m], lo[m], s, s - 0.3 >= 2.0, step_deg


def instants(model, n):
    """n one-second instants: (ns, state, links) with the core's ephemeris and geometry."""
    t0 = model.start_unix_ns
    return [(t0 + k * 1_000_000_000, *model.at_unix_ns(t0 + k * 1_000_000_000))
            for k in range(n)]


def bench_viz(model, n_s):
    from bellshadow_ros.viz import SceneRecorder
    from bellshadow_ros.viz.blueprint import default_blueprint
    from bellshadow_ros.viz.sinks import open_sinks
    data = instants(model, n_s)
    ids = [s.id for s in model.constellation.satellites]
    with tempfile.TemporaryDirectory() as tmp:
        sinks = open_sinks("save", rrd_path=os.path.join(tmp, "viz.rrd"), connect_url="",
                           grpc_port=1, web_port=1, blueprint=default_blueprint())
        scene = SceneRecorder(sinks.rec)
        scene.start()
        st = model.registry
        n_msgs = n_cells = 0
        t0 = time.perf_counter()
        scene.stations(data[0][0], [s.id for s in st], [s.latitude_deg for s in st],
                       [s.longitude_deg for s in st], [s.height_m for s in st])
        for k, (ns, state, links) in enumerate(data):
            lat, lon = np.degrees(state.latitude_rad), np.degrees(state.longitude_rad)
            scene.ephemeris(ns, ids, state.position_ecef_m, lat, lon)
            scene.links(ns, links.link_ids, links.end_a, links.end_b, links.visible)
            for j in np.nonzero(links.visible)[0]:
                scene.bell_test(ns, links.link_ids[j], 2.5, 0.05, 3.0, True, 0.03, 1e3)
            n_msgs += 3
            if k % SHADOW_PERIOD_S == 0:
                for i, sid in enumerate(ids):
                    la, lo, s, inside, step = shadow_cells(lat[i], lon[i])
                    scene.shadow(ns, "single_downlink", [sid], la, lo, s, inside,
                                 np.ones(la.size, bool), step, 1e12, 2e12)
                    n_msgs += 1
                    n_cells += la.size
        sinks.close()
        dt = time.perf_counter() - t0
        size = os.path.getsize(os.path.join(tmp, "viz.rrd"))
    print(f"viz layer into .rrd: {n_msgs / dt:,.0f} messages/s, {n_s / dt:,.1f} sim s per "
          f"wall s ({n_s} sim s, {n_cells:,} shadow cells = {n_cells / dt:,.0f} cells/s, "
          f"{size / 1e6:.1f} MB, including the final flush)")


def bench_node(cfg_path, model, wall_s, time_scale):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from bellshadow_msgs.msg import (
        BellShadow,
        BellTest,
        BellTestArray,
        Ephemeris,
        GroundStationArray,
        LinkGeometryArray,
    )
    from bellshadow_ros.launcher import node_command
    from bellshadow_ros.nodes import common
    from bellshadow_ros.nodes.common.convert import ephemeris_msg, links_msg, stations_msg, time_msg

    proc = subprocess.Popen(node_command("rerun_recorder", cfg_path), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    rclpy.init()
    node = Node("bench_recorder")
    pubs = {"clock": node.create_publisher(Clock, "/clock", common.CLOCK),
            "eph": node.create_publisher(Ephemeris, common.TOPIC_EPHEMERIS, common.RELIABLE),
            "links": node.create_publisher(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY,
                                           common.RELIABLE),
            "st": node.create_publisher(GroundStationArray, common.TOPIC_GROUND_STATIONS,
                                        common.LATCHED),
            "bell": node.create_publisher(BellTestArray, "/bell_tests", common.RELIABLE),
            "shadow": node.create_publisher(BellShadow, "/shadows/single_downlink",
                                            common.RELIABLE)}
    diags = []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: diags.extend(s for s in m.status
                                                    if s.name.endswith(": recorder")), 10)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() for k, p in pubs.items() if k != "clock"):
            rclpy.spin_once(node, timeout_sec=0.1)
        sats = model.constellation.satellites
        ids = [s.id for s in sats]
        pubs["st"].publish(stations_msg(model.registry, model.start_unix_ns))
        n_pre = int(wall_s * time_scale) + 1

        def messages(k, ns, state, links):
            out = [("eph", ephemeris_msg(state, sats, ns)), ("links", links_msg(links, ns))]
            tests = []
            for j in np.nonzero(links.visible)[0]:
                t = BellTest(link_id=links.link_ids[j], s_mean=2.5, s_sigma=0.05, n_sigma=3.0,
                             passed=True, qber=0.03, coincidence_rate_hz=1e3)
                t.header.stamp = time_msg(ns)
                tests.append(t)
            b = BellTestArray(tests=tests)
            b.header.stamp = time_msg(ns)
            out.append(("bell", b))
            if k % SHADOW_PERIOD_S == 0:
                lat, lon = np.degrees(state.latitude_rad), np.degrees(state.longitude_rad)
                for i, sid in enumerate(ids):
                    la, lo, s, inside, step = shadow_cells(lat[i], lon[i])
                    m = BellShadow(scenario="single_downlink", satellite_ids=[sid],
                                   grid_step_deg=step, latitude_deg=la.tolist(),
                                   longitude_deg=lo.tolist(), s_mean=s.tolist(),
                                   in_shadow=inside.tolist(), visible=[True] * la.size,
                                   n_sigma=3.0)
                    m.header.stamp = time_msg(ns)
                    out.append(("shadow", m))
            return out
        print(f"preparing {n_pre} sim s of messages ...", flush=True)
        plan = [messages(k, *x) for k, x in enumerate(instants(model, n_pre))]

        global_scale = [time_scale]

        def received():
            if not diags:
                return 0
            return int({kv.key: kv.value for kv in diags[-1].values}["messages"])

        def restamp(msg, ns):
            msg.header.stamp = time_msg(ns)
            for t in getattr(msg, "tests", ()):
                t.header.stamp = time_msg(ns)

        def run(paced: bool, label: str, start_ns: int):
            """Publish the plan with sim time starting at start_ns (runs never overlap)."""
            base = received()
            n_diag = len(diags)
            sent = 0
            t0 = time.monotonic()
            pubs["clock"].publish(Clock(clock=time_msg(start_ns)))
            late_s = 0.0  # how late this process itself published a batch, wall s
            for k, batch in enumerate(plan):
                ns = start_ns + k * 1_000_000_000
                scale = global_scale[0]
                if paced:  # sim time runs at `scale`; publish each sim second when it is due
                    while time.monotonic() < t0 + k / scale:
                        rclpy.spin_once(node, timeout_sec=0.005)
                        pubs["clock"].publish(Clock(clock=time_msg(
                            start_ns + int((time.monotonic() - t0) * scale * 1e9))))
                else:
                    pubs["clock"].publish(Clock(clock=time_msg(ns)))
                    rclpy.spin_once(node, timeout_sec=0.0)
                if paced:
                    late_s = max(late_s, time.monotonic() - (t0 + k / scale))
                for topic, msg in batch:
                    restamp(msg, ns)
                    pubs[topic].publish(msg)
                    sent += 1
            t_pub = time.monotonic() - t0
            # Wait until everything is recorded, or nothing more arrives for 5 s (lost).
            last, t_last = received(), time.monotonic()
            while received() - base < sent and time.monotonic() - t_last < 5.0:
                rclpy.spin_once(node, timeout_sec=0.1)
                if received() != last:
                    last, t_last = received(), time.monotonic()
            t_all = t_last - t0
            got = received() - base
            vals = [{kv.key: kv.value for kv in d.values} for d in diags[n_diag:]]
            mean = [float(v["logged_lag_mean_s"]) for v in vals]
            mx = [float(v["logged_lag_max_s"]) for v in vals]
            mean = [x for x in mean if np.isfinite(x)]
            mx = [x for x in mx if np.isfinite(x)]
            busy = [float(v["busy_fraction"]) for v in vals]
            worst = max(vals, key=lambda v: float(v["logged_lag_max_s"])
                        if v["logged_lag_max_s"] != "nan" else -1.0)["logged_lag_max_topic"]
            lag_txt = (f"lag behind sim time when handed to Rerun (/clock - stamp, sim s): mean "
                       f"{np.mean(mean):.2f}, max {np.max(mx):.2f} (on {worst}); recorder busy "
                       f"{100 * np.mean(busy):.0f} % of wall time in its callbacks; this "
                       f"publisher was at most {late_s * scale:.2f} sim s late itself"
                       if mean else "lag: no diagnostics")
            lost = f" ({sent - got} lost in transport)" if got < sent else ""
            print(f"node, {label}: {sent} messages ({len(plan)} sim s) published in "
                  f"{t_pub:.1f} wall s, {got} recorded{lost} after {t_all:.1f} wall s -> "
                  f"{got / t_all:,.1f} messages/s sustained, {len(plan) / t_all:.1f} sim s per "
                  f"wall s; {lag_txt}", flush=True)
            return got, sent
        end = time.monotonic() + 10  # the stations message is counted before the runs
        while time.monotonic() < end and received() < 1:
            rclpy.spin_once(node, timeout_sec=0.1)
        run(True, f"paced at time_scale {time_scale:g}", model.start_unix_ns)
        global_scale[0] = time_scale * 5
        run(True, f"paced at time_scale {time_scale * 5:g}",
            model.start_unix_ns + (len(plan) + 10) * 1_000_000_000)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.send_signal(2)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--wall-s", type=float, default=20.0, help="wall seconds of the paced run")
    ap.add_argument("--time-scale", type=float, default=10.0, help="sim s per wall s (paced)")
    ap.add_argument("--viz-sim-s", type=int, default=120, help="sim seconds for part 1")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path, cfg = scenario(tmp)
        model = EphemerisModel.from_config(cfg)
        print(f"scenario: {len(model.constellation)} satellites (polar ring), "
              f"{len(model.registry)} stations, shadows every {SHADOW_PERIOD_S} sim s per "
              f"satellite of ~{shadow_cells(0.0, 0.0)[0].size} cells", flush=True)
        bench_viz(model, a.viz_sim_s)
        try:
            import bellshadow_msgs.msg  # noqa: F401
        except ImportError as e:
            print(f"node benchmark skipped: {e}")
            return
        bench_node(path, model, a.wall_s, a.time_scale)


if __name__ == "__main__":
    main()
