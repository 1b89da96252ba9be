"""Soak benchmark (not a test): the resident memory of every process of a long run.

    python bench/bench_soak.py [--minutes 10] [--time-scale 10] [--sample-s 10]
    bellshadow bench soak

Runs the whole graph (``bellshadow launch``: ephemeris, link_emulator, bell_test, shadow,
rerun_recorder in auto mode: save and serve) on config/default.yaml with the paper's
10-satellite polar ring at ``--time-scale`` (the serve memory limit ``--server-memory-limit``),
samples the RSS of every node process every ``--sample-s`` wall seconds for ``--minutes``, and
prints per process the RSS at the first and last sample and the slope of a least-squares line
through the samples after the first minute and over the second half (MB per wall minute;
target: flat, under 1 MB/min). ``--recorder-mode save | serve`` measures one sink alone; the
serve buffer first fills up to its limit, so the second half is the steady state.
Everything runs on this machine, discovery on localhost.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import psutil
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from bellshadow_ros.core.procs import session_domain_id  # noqa: E402


def soak_config(tmp: str, minutes: float, time_scale: float, memory_limit: str,
                mode: str = "auto") -> str:
    with open(os.path.join(ROOT, "config", "default.yaml"), encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    cfg["ground_stations_file"] = os.path.join(ROOT, "config", cfg["ground_stations_file"])
    cfg["time"].update(time_scale=time_scale, duration_s=minutes * 60.0 * time_scale + 60.0)
    cfg["constellation"]["synthetic"][0].update(n_satellites=10)
    cfg["recorder"].update(mode=mode, rrd_path=os.path.join(tmp, "soak.rrd"),
                           server_memory_limit=memory_limit)
    path = os.path.join(tmp, "soak.yaml")
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(cfg, f)
    return path


def node_processes(launcher: psutil.Process) -> dict:
    """{node name: process} of the launcher's children (by their module name)."""
    out = {}
    for child in launcher.children(recursive=False):
        try:
            cmd = child.cmdline()
        except psutil.Error:
            continue
        for part in cmd:
            if part.startswith("bellshadow_ros.nodes."):
                out[part.rsplit(".", 1)[1].removesuffix("_node")] = child
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--time-scale", type=float, default=10.0)
    ap.add_argument("--sample-s", type=float, default=10.0)
    ap.add_argument("--server-memory-limit", default="64MiB")
    ap.add_argument("--recorder-mode", default="auto", choices=("auto", "save", "serve"),
                    help="where the recorder sends its recording (default auto: save and serve)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bellshadow-soak-") as tmp:
        path = soak_config(tmp, args.minutes, args.time_scale, args.server_memory_limit,
                           args.recorder_mode)
        # one DDS domain on localhost: the exported ROS_DOMAIN_ID, or a random one of 1-101
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   ROS_DOMAIN_ID=session_domain_id())
        log = open(os.path.join(tmp, "launch.log"), "w", encoding="utf-8")
        proc = subprocess.Popen([sys.executable, "-m", "bellshadow_ros.cli", "launch", path],
                                stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
        launcher = psutil.Process(proc.pid)
        samples: dict[str, list] = {}
        t0 = time.monotonic()
        try:
            while time.monotonic() - t0 < args.minutes * 60.0 and proc.poll() is None:
                now = (time.monotonic() - t0) / 60.0
                for name, p in node_processes(launcher).items():
                    try:
                        samples.setdefault(name, []).append((now, p.memory_info().rss / 1e6))
                    except psutil.Error:
                        pass
                time.sleep(args.sample_s)
        finally:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGINT)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
            log.close()
        print(f"soak: 10-satellite ring, time scale {args.time_scale:g}, recorder "
              f"{args.recorder_mode} (server memory limit {args.server_memory_limit}), "
              f"{(time.monotonic() - t0) / 60:.1f} wall min, RSS every {args.sample_s:g} s")
        worst = worst2 = 0.0
        for name, s in sorted(samples.items()):
            t = np.array([x for x, _ in s])
            m = np.array([y for _, y in s])
            late = t >= min(1.0, t[-1] / 2)
            half = t >= t[-1] / 2
            slope = float(np.polyfit(t[late], m[late], 1)[0]) if late.sum() >= 3 else float("nan")
            slope2 = float(np.polyfit(t[half], m[half], 1)[0]) if half.sum() >= 3 else float("nan")
            worst = max(worst, slope) if np.isfinite(slope) else worst
            worst2 = max(worst2, slope2) if np.isfinite(slope2) else worst2
            print(f"  {name:15s} RSS {m[0]:7.1f} MB -> {m[-1]:7.1f} MB (max {m.max():7.1f}); "
                  f"slope after the first minute {slope:+.2f} MB/min, over the second half "
                  f"{slope2:+.2f} MB/min")
        print("  RSS at each wall minute, MB:")
        for name, s in sorted(samples.items()):
            t = np.array([x for x, _ in s])
            m = np.array([y for _, y in s])
            marks = [m[np.argmin(np.abs(t - k))] for k in range(int(t[-1]) + 1)]
            print(f"    {name:15s} " + " ".join(f"{x:6.1f}" for x in marks))
        print(f"largest slope {worst:+.2f} MB/min after the first minute, {worst2:+.2f} MB/min "
              "over the second half (target < 1 MB/min; the serve buffer fills up to "
              "--server-memory-limit first)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
