"""Benchmark (not a test): the count-mode graph of a 100-satellite Walker shell with 50
stations, whole and in two shards, on one host and across two hosts (network namespaces).

    python bench/bench_shards.py [--wall-s 40] [--time-scale 20] [--modes single,two,netns]
                                 [--data-planes per_link,batched]
    bellshadow bench shards

The shell is config/walker_100.yaml (53 deg: 100/10/1, 550 km) with 50 stations (20 cities
and a 30-point grid), count mode, a test of 30 windows of 1 ms per link every 10 sim s. Modes:

* ``single``: ephemeris, link_emulator, bell_test, one process each (``bellshadow launch``);
* ``two``: the same as shards 1/2 (with the ephemeris) and 2/2, two launches on this host;
* ``netns``: shard 1/2 and the ephemeris in one network namespace, shard 2/2 in another,
  joined by a veth pair (198.18.0.0/15), DDS over UDP (needs root).

The real-time factor is the sim time of the windows every bell_test (shard) has received, per
wall second, from the moment every bell_test has its first windows (that warm-up, mostly the
creation of 5000 links' topics, is printed too); the graph's is its slowest shard's. The
ephemeris' own rate (sim s of its /clock per wall s) is printed beside it: when the two are
equal the clock, not the shards, is the cap. Each mode runs with each data plane
(``link_emulator.data_plane``: a topic per link, or one per shard), and prints the graph's
topics with a publisher beside it. Prints numbers; never passes or fails.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "test"))
sys.path.insert(0, os.path.join(ROOT, "bench"))

from bellshadow_ros.core.procs import session_domain_id  # noqa: E402

#: 100 satellites x 50 stations (count mode, single downlink).
LINKS = 5000


def stations() -> list:
    from bench_graph import RING_STATIONS  # the 20 cities of the graph benchmark
    out = [{"id": i, "latitude_deg": la, "longitude_deg": lo} for i, la, lo in RING_STATIONS]
    for k, lat in enumerate((-45.0, -15.0, 15.0, 45.0, 30.0)):
        for j in range(6):
            out.append({"id": f"grid_{k}_{j}", "latitude_deg": lat,
                        "longitude_deg": -180.0 + 60.0 * j + 12.0 * k})
    return out


def bench_config(tmp: str, time_scale: float, wall_s: float, data_plane: str) -> str:
    with open(os.path.join(ROOT, "config", "walker_100.yaml"), encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    cfg.pop("ground_stations_file", None)
    cfg["ground_stations"] = stations()
    cfg["links"] = {"space_links": False}
    cfg["time"] = {"start_utc": "2026-06-21T00:00:00Z", "time_scale": time_scale,
                   "clock_rate_hz": 100.0, "duration_s": 0.0}
    cfg["bell"] = {"t_acq_s": 1e-3, "n_runs": 30}
    cfg["link_emulator"] = {"test_period_s": 10.0, "data_plane": data_plane}
    cfg["launch"] = {"nodes": ["ephemeris", "link_emulator", "bell_test"]}
    path = os.path.join(tmp, f"walker_shards_{data_plane}.yaml")
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(cfg, f)
    return path


def measure(wall_s: float, max_warmup_s: float, n_shards: int, links: int = LINKS) -> dict:
    """In this process: listen to /diagnostics until ``n_shards`` bell_test nodes have all
    their links (``links / n_shards``) and windows (at most ``max_warmup_s``), then ``wall_s``
    more; the real-time factors over those ``wall_s`` and how long the warm-up took
    (planning 5000 links is the slow part: each is a topic, a publisher and a subscription,
    and a node creating them processes no window meanwhile)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from bellshadow_ros.core.shard import base_node_name
    rclpy.init()
    node = Node("bench_shards_probe")
    seen = {}

    def on_diag(msg):
        now = time.monotonic()
        for st in msg.status:
            who = st.name.split(":")[0].strip().lstrip("/")
            values = {kv.key: kv.value for kv in st.values}
            seen.setdefault(who, []).append((now, values))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    start = time.monotonic()

    def working() -> int:
        return sum(1 for who, rows in seen.items() if base_node_name(who) == "bell_test"
                   and rows[-1][1].get("last_window_end_s", "nan") != "nan"
                   and int(rows[-1][1].get("links", 0)) >= links // n_shards)
    while time.monotonic() - start < max_warmup_s and working() < n_shards:
        rclpy.spin_once(node, timeout_sec=0.1)
    t0, bytes0 = time.monotonic(), interface_bytes()
    while time.monotonic() - t0 < wall_s:
        rclpy.spin_once(node, timeout_sec=0.1)
    net_bytes = interface_bytes() - bytes0
    topics = [t for t, _ in node.get_topic_names_and_types()]
    published = sum(1 for t in topics if any(i.node_name != "bench_shards_probe"
                                             for i in node.get_publishers_info_by_topic(t)))
    # DDS endpoints: every publisher and subscription of the graph's nodes, on every topic
    endpoints = sum(1 for t in topics for i in (*node.get_publishers_info_by_topic(t),
                                                *node.get_subscriptions_info_by_topic(t))
                    if i.node_name != "bench_shards_probe")
    node.destroy_node()
    rclpy.shutdown()
    out = {"shards": {}, "clock": None, "warmup_s": t0 - start, "topics": published,
           "endpoints": endpoints, "not_emulated": 0, "recorder": None,
           "net_bytes_per_wall_s": net_bytes / wall_s}
    for who, rows in seen.items():
        if base_node_name(who) == "rerun_recorder" and rows:
            lags = [float(v.get("lag_behind_sim_s", "nan")) for t, v in rows if t >= t0]
            last = rows[-1][1]
            out["recorder"] = {"lag_max_s": max(lags, default=float("nan")),
                               **{k: int(last.get(k, 0)) for k in (
                                   "bag_windows_published", "bag_windows_recorded",
                                   "bag_windows_dropped", "bag_windows_unheard",
                                   "bag_dropped_messages")}}
        if base_node_name(who) == "link_emulator" and rows:   # the run's, so far
            out["not_emulated"] += int(rows[-1][1].get("windows_without_geometry", 0))
        rows = [r for r in rows if r[0] >= t0]
        kind = base_node_name(who)
        key = {"bell_test": "last_window_end_s", "ephemeris": "sim_time_s"}.get(kind)
        rows = [(t, float(v[key])) for t, v in rows if key and v.get(key, "nan") != "nan"]
        if len(rows) < 2:
            continue
        (ta, a), (tb, b) = rows[0], rows[-1]
        rate = (b - a) / (tb - ta) if tb > ta else float("nan")
        if kind == "bell_test":
            out["shards"][who] = rate
        else:
            out["clock"] = rate
    return out


def interface_bytes() -> int:
    """Bytes received and sent by this network namespace's interfaces but loopback (in a
    namespace of test/netns.py: its veth end, that is, the traffic between the two hosts)."""
    total = 0
    for name in os.listdir("/sys/class/net"):
        if name == "lo":
            continue
        for way in ("rx_bytes", "tx_bytes"):
            try:
                with open(f"/sys/class/net/{name}/statistics/{way}", encoding="ascii") as f:
                    total += int(f.read())
            except (OSError, ValueError):
                pass
    return total


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


def run_mode(mode: str, path: str, tmp: str, wall_s: float, warmup_s: float,
             links: int = LINKS) -> dict:
    launch = [sys.executable, "-m", "bellshadow_ros.cli", "launch", path]
    shard2 = ["--nodes", "link_emulator,bell_test", "--shard", "2/2"]
    n = 1 if mode == "single" else 2
    measure_cmd = [os.path.abspath(__file__), "--measure", str(wall_s), str(warmup_s), str(n),
                   str(links)]
    procs, logs = [], []
    net = None
    try:
        if mode == "netns":
            from netns import TwoHosts
            net = TwoHosts()
            for k, args in (("b", launch[1:] + shard2), ("a", launch[1:] + ["--shard", "1/2"])):
                p, log = net.popen(k, args, os.path.join(tmp, f"{mode}_{k}.log"))
                procs.append(p)
                logs.append(log)
            p, log = net.popen("b", measure_cmd, os.path.join(tmp, f"{mode}_measure.log"))
            logs.append(log)
            p.wait(timeout=warmup_s + wall_s + 60)
            rx = net.rx_bytes("a") + net.rx_bytes("b")     # both ways over the veth pair
        else:
            env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
            cmds = [launch] if mode == "single" else [launch + shard2,
                                                      launch + ["--shard", "1/2"]]
            for i, cmd in enumerate(cmds):
                log = open(os.path.join(tmp, f"{mode}_{i}.log"), "w", encoding="utf-8")
                procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                              env=env, start_new_session=True))
                logs.append(log)
            log = open(os.path.join(tmp, f"{mode}_measure.log"), "w", encoding="utf-8")
            logs.append(log)
            subprocess.run([sys.executable, *measure_cmd], stdout=log, stderr=subprocess.STDOUT,
                           env=env, timeout=warmup_s + wall_s + 60)
            rx = None
    finally:
        _stop(procs)
        for log in logs:
            log.close()
        if net is not None:
            net.delete()
    with open(os.path.join(tmp, f"{mode}_measure.log"), encoding="utf-8") as f:
        lines = [line for line in f if line.startswith("{")]
    result = json.loads(lines[-1]) if lines else {"shards": {}, "clock": None}
    result["rx_bytes"] = rx
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wall-s", type=float, default=40.0)
    ap.add_argument("--warmup-s", type=float, default=300.0,
                    help="at most this long for every bell_test to report windows")
    ap.add_argument("--time-scale", type=float, default=20.0)
    ap.add_argument("--modes", default="single,two,netns")
    ap.add_argument("--data-planes", default="per_link,batched")
    ap.add_argument("--measure", nargs=4, type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    os.environ["ROS_DOMAIN_ID"] = session_domain_id()
    if args.measure:
        wall, warm, n, links = args.measure
        print(json.dumps(measure(wall, warm, int(n), int(links))), flush=True)
        return 0
    print(f"shards: 100-satellite Walker 53 deg 100/10/1 at 550 km, 50 stations (5000 "
          f"links), count mode, a test per link per 10 sim s, ephemeris at "
          f"{args.time_scale:g}x; {args.wall_s:g} wall s once every bell_test has windows",
          flush=True)
    with tempfile.TemporaryDirectory(prefix="bellshadow-shards-") as tmp:
        for plane, mode in [(p, m) for m in args.modes.split(",")
                            for p in args.data_planes.split(",")]:
            path = bench_config(tmp, args.time_scale, args.wall_s, plane)
            try:
                r = run_mode(mode, path, tmp, args.wall_s, args.warmup_s)
            except Exception as e:  # noqa: BLE001 - a benchmark prints what failed, goes on
                print(f"  {mode:7s} {plane:8s} failed: {type(e).__name__}: {e}", flush=True)
                continue
            shards = r["shards"]
            rtf = min(shards.values()) if shards else float("nan")
            clock = r["clock"] if r["clock"] is not None else float("nan")
            per = ", ".join(f"{k} {v:.1f}x" for k, v in sorted(shards.items()))
            net = (f"; the veth pair carried {r['rx_bytes'] / 1e6:.0f} MB"
                   if r["rx_bytes"] else "")
            print(f"  {mode:7s} {plane:8s} real-time factor {rtf:5.1f}x (slowest bell_test; "
                  f"{per}); ephemeris clock {clock:.1f}x; first windows at every bell_test "
                  f"after {r.get('warmup_s', float('nan')):.0f} wall s; "
                  f"{r.get('topics', '?')} topics with a publisher; windows not emulated "
                  f"{r.get('not_emulated', '?')}"
                  f"{'' if not r.get('not_emulated') else ' (the factor does not count)'}"
                  f"{net}", flush=True)
            logs = sorted(f for f in os.listdir(tmp) if f.startswith(mode) and "measure" not in f)
            if not shards:
                for f in logs:
                    with open(os.path.join(tmp, f), encoding="utf-8") as fh:
                        print(f"    {f}: ...{fh.read()[-1500:]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
