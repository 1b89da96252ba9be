"""Benchmark (not a test): the live count-mode graph at constellation scale, batched data plane.

    python bench/bench_constellation.py [--sizes 100,1000] [--layouts whole,two,netns]
                                        [--time-scales 20] [--wall-s 40]
    bellshadow bench constellation

Sizes:

* ``100``: config/walker_100.yaml's shell (53 deg: 100/10/1 at 550 km) over 50 stations (the
  shards benchmark's: 20 cities and a 30-point grid), 5000 links;
* ``1000``: config/walker_1000.yaml (53 deg: 1000/40/1 at 550 km) over its 100 observatories
  and cities (config/world_100_stations.yaml), 100 000 links.

Both in count mode (a test of 30 windows of 1 ms per link every 10 sim s), the nodes ephemeris,
link_emulator, bell_test and rerun_recorder (saving an .rrd and a bag; no shadow node). Layouts:
``whole`` (one launch), ``two`` (shards 1/2 with the ephemeris and the recorder, and 2/2, two
launches on this host), ``netns`` (the same two in two network namespaces joined by a veth pair
in 198.18.0.0/15, DDS over UDP: needs root).

Each run prints one line, beginning with the size and layout (``1000 satellites x 100 stations,
whole:``) and holding ``real-time factor X`` (sim s of windows at the slowest bell_test per wall
s, once every bell_test has all its links and windows), ``warm-up Y s`` (launch to then), the
windows not emulated (the factor counts only at 0), the ephemeris' clock, the DDS endpoints
(publishers and subscriptions of the graph's nodes), the recorder's greatest lag behind
/clock and its bag's windows published, recorded and dropped, and for ``netns`` the bytes per
sim second over the veth pair. After the runs of a size and layout at several clocks: the
highest clock at which no window went unemulated. Prints numbers; never passes or fails.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "test"))
sys.path.insert(0, os.path.join(ROOT, "bench"))

import bench_shards  # noqa: E402

from bellshadow_ros.core.procs import session_domain_id  # noqa: E402

NODES = ["ephemeris", "link_emulator", "bell_test", "rerun_recorder"]
#: size -> (satellites, stations)
SIZES = {"100": (100, 50), "1000": (1000, 100)}


def size_config(size: str, tmp: str, time_scale: float) -> str:
    """The benchmark's config of ``size`` at ``time_scale``, written to ``tmp``."""
    if size == "100":
        with open(bench_shards.bench_config(tmp, time_scale, 0.0, "batched"),
                  encoding="utf-8") as f:
            cfg = yaml.safe_load(f)
    else:
        with open(os.path.join(ROOT, "config", "walker_1000.yaml"), encoding="utf-8") as f:
            cfg = yaml.safe_load(f)
        cfg["ground_stations_file"] = os.path.join(ROOT, "config", cfg["ground_stations_file"])
        cfg.pop("shadow", None)
    cfg["time"] = dict(cfg["time"], time_scale=time_scale, duration_s=0.0)
    cfg["link_emulator"] = dict(cfg.get("link_emulator", {}), data_plane="batched")
    cfg["launch"] = {"nodes": NODES}
    cfg["recorder"] = {"mode": "save", "rrd_path": os.path.join(tmp, f"c{size}.rrd"),
                       "bag_path": os.path.join(tmp, f"c{size}_{time_scale:g}_bag")}
    path = os.path.join(tmp, f"constellation_{size}_{time_scale:g}.yaml")
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(cfg, f)
    return path


def line(size: str, layout: str, scale: float, r: dict) -> str:
    sats, stations = SIZES[size]
    shards = r.get("shards") or {}
    rtf = min(shards.values()) if shards else float("nan")
    clock = r["clock"] if r.get("clock") is not None else float("nan")
    missed = r.get("not_emulated", "?")
    out = (f"{sats} satellites x {stations} stations, {layout}: real-time factor {rtf:.1f} "
           f"(clock {scale:g}x, ephemeris at {clock:.1f}x), warm-up "
           f"{r.get('warmup_s', float('nan')):.0f} s, windows not emulated {missed}"
           f"{'' if missed == 0 else ' (the factor does not count)'}, "
           f"{r.get('endpoints', '?')} DDS endpoints, {r.get('topics', '?')} topics")
    rec = r.get("recorder")
    if rec:
        out += (f", recorder lag {rec['lag_max_s']:.1f} sim s at most, bag windows "
                f"{rec['bag_windows_recorded']} recorded of {rec['bag_windows_published']} "
                f"published, {rec['bag_windows_dropped']} dropped "
                f"({rec['bag_dropped_messages']} messages), "
                f"{rec.get('bag_windows_unheard', 0)} not heard yet")
    if layout == "netns" and clock == clock and clock > 0:
        out += (f", {r['net_bytes_per_wall_s'] / clock / 1e3:.0f} kB per sim s between "
                f"the namespaces")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,1000")
    ap.add_argument("--layouts", default="whole,two,netns")
    ap.add_argument("--time-scales", default="20",
                    help="ephemeris clocks to run each size and layout at, e.g. 1,5,10")
    ap.add_argument("--wall-s", type=float, default=40.0)
    ap.add_argument("--warmup-s", type=float, default=300.0,
                    help="at most this long for every bell_test to report windows")
    args = ap.parse_args()
    os.environ["ROS_DOMAIN_ID"] = session_domain_id()
    modes = {"whole": "single", "two": "two", "netns": "netns"}
    print(f"constellation: count mode, batched data plane, nodes {', '.join(NODES)}; "
          f"{args.wall_s:g} wall s once every bell_test has windows", flush=True)
    for size in args.sizes.split(","):
        sats, stations = SIZES[size]
        for layout in args.layouts.split(","):
            clean = []
            for scale in (float(s) for s in args.time_scales.split(",")):
                with tempfile.TemporaryDirectory(prefix="bellshadow-constellation-") as tmp:
                    path = size_config(size, tmp, scale)
                    try:
                        r = bench_shards.run_mode(modes[layout], path, tmp, args.wall_s,
                                                  args.warmup_s, links=sats * stations)
                    except Exception as e:  # noqa: BLE001 - print what failed, go on
                        print(f"{sats} satellites x {stations} stations, {layout}: clock "
                              f"{scale:g}x failed: {type(e).__name__}: {e}", flush=True)
                        continue
                    print(line(size, layout, scale, r), flush=True)
                    if r.get("not_emulated") == 0 and r.get("shards"):
                        clean.append(scale)
                    if not r.get("shards"):
                        for f in sorted(os.listdir(tmp)):
                            if f.endswith(".log"):
                                with open(os.path.join(tmp, f), encoding="utf-8") as fh:
                                    print(f"    {f}: ...{fh.read()[-1500:]}")
            best = max(clean, default=math.nan)
            print(f"{sats} satellites x {stations} stations, {layout}: highest clock with "
                  f"every window emulated {best:g}x (of {args.time_scales})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
