"""Benchmark: whole-Earth single-downlink shadow snapshots, both engines.

    python bench/bench_shadows.py                  # every case below
    python bench/bench_shadows.py --quick          # 1 deg only
    python bench/bench_shadows.py --engines tabulated --cases walker_100

Cases: the paper's 10-satellite polar ring at 500 km on 1 deg and 0.25 deg grids (lat/lon
and equal-area), and the 100-satellite Walker delta shell of ``config/walker_100.yaml``
(53 deg, 10 planes, 550 km) on 0.25 deg grids. Table I hardware, 1 kHz background, 100 Hz dark
counts, t_acq = 1 ms, 30 runs, 1 sigma, physical accidentals, CHSH settings. Each engine
(``monte_carlo``, ``tabulated``) runs in this process (1 worker) and in as many processes as
the machine has cores (``ShadowParams.workers``: the same shadows). Each (case, engine,
workers) runs in a fresh Python process, so its peak resident memory is its own.

Prints per line: the wall time of one snapshot (median over instants 60 s apart), the visible
and sampled (satellite, cell) pairs, the mean shadow fraction (and, tabulated, the expected
one), the real-time factor when every satellite's shadow is updated once per sim second
(1 s / wall time), the target where the issue sets one (ring at 0.25 deg >= 10x, Walker 100
at 0.25 deg >= 1x), and the peak RSS of the process and of its largest worker.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EPOCH = "2026-06-21T00:00:00Z"
#: (name, step_deg, kind, target real-time factor or None)
CASES = [("ring_10", 1.0, "latlon", None), ("ring_10", 1.0, "equal_area", None),
         ("ring_10", 0.25, "latlon", 10.0), ("ring_10", 0.25, "equal_area", 10.0),
         ("walker_100", 0.25, "latlon", 1.0), ("walker_100", 0.25, "equal_area", 1.0)]
ENGINES = ("monte_carlo", "tabulated")


def _peak_rss_mb(pid="self") -> float:
    """VmHWM (peak resident set) of a process, MB (NaN where /proc does not say)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def one(case, step, kind, engine, workers):
    """Time one (case, engine, workers) here; returns a dict of figures."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.path.insert(0, ROOT)
    import numpy as np

    from bellshadow_ros.core.earth.grid import make_grid
    from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale, walker
    from bellshadow_ros.core.shadow import ShadowParams, compute_shadows
    from bellshadow_ros.core.shadow.parallel import _POOLS

    sats = (polar_ring(10, 500e3, EPOCH) if case == "ring_10"
            else walker("delta", 100, 10, 1, 550e3, 53.0, EPOCH))
    c = Constellation(sats)
    ts = timescale()
    rng = np.random.default_rng(20261212)
    # (engine left out for the Monte Carlo: the script also times revisions before engines)
    params = ShadowParams(key_settings=False, workers=workers, **({} if engine == "monte_carlo" else
                                              {"engine": engine}))
    grid = make_grid(step, kind)
    st = c.at(ts.utc(2026, 6, 21, 0, 0, 0.0))
    # warm-up outside the timing: the pool, the pass table, the grid's cached normals
    compute_shadows(rng, "single_downlink", st.ids, st.position_ecef_m, st.velocity_ecef_mps, 0,
                    grid, params)
    slow = engine == "monte_carlo" and (step < 1.0)
    n_rep = 1 if slow and case == "walker_100" else (3 if slow else 5)
    times, cpu, out = [], [], None
    for k in range(n_rep):
        st = c.at(ts.utc(2026, 6, 21, 0, 1, 60.0 * k))
        t0, c0 = time.perf_counter(), time.process_time()
        out = compute_shadows(rng, "single_downlink", st.ids, st.position_ecef_m,
                              st.velocity_ecef_mps, 0, grid, params)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    pool_pids = [p.pid for ex in _POOLS.values() for p in getattr(ex, "_processes", {}).values()]
    return {"wall_s": float(np.median(times)), "best_s": min(times), "cpu_s": float(np.median(cpu)),
            "n_rep": n_rep, "cells": len(grid),
            "visible": int(sum(s.cells.size for s in out)),
            "sampled": int(sum(int(s.sampled.sum()) for s in out)),
            "fraction": float(np.mean([s.fraction for s in out])),
            "expected_fraction": float(np.mean([getattr(s, "expected_fraction", np.nan)
                                                for s in out])),
            "rss_mb": _peak_rss_mb(),
            "worker_rss_mb": max([_peak_rss_mb(p) for p in pool_pids], default=float("nan"))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the 1 deg cases only")
    ap.add_argument("--engines", default=",".join(ENGINES))
    ap.add_argument("--cases", default="ring_10,walker_100")
    ap.add_argument("--one", nargs=5, metavar=("CASE", "STEP", "KIND", "ENGINE", "WORKERS"),
                    help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        case, step, kind, engine, workers = a.one
        print(json.dumps(one(case, float(step), kind, engine, int(workers))))
        return
    cores = os.cpu_count() or 1
    engines = [e for e in a.engines.split(",") if e]
    cases = [c for c in CASES if c[0] in a.cases.split(",") and (not a.quick or c[1] >= 1.0)]
    print(f"{cores} cores; one snapshot = every satellite's single-downlink shadow", flush=True)
    for case, step, kind, target in cases:
        for engine in engines:
            for workers in sorted({1, cores}):
                r = subprocess.run([sys.executable, __file__, "--one", case, str(step), kind,
                                    engine, str(workers)], capture_output=True, text=True)
                if r.returncode != 0:
                    print(f"{case} {step:g} deg {kind} {engine} x{workers}: failed\n{r.stderr}")
                    continue
                f = json.loads(r.stdout.strip().splitlines()[-1])
                rtf = 1.0 / f["wall_s"]
                tgt = "" if target is None else \
                    f" (target >= {target:g}x: {'met' if rtf >= target else 'not met'})"
                exp = "" if engine != "tabulated" else f", expected {f['expected_fraction']:.3f}"
                print(f"{case} {step:g} deg {kind} ({f['cells']} cells), {engine}, {workers} "
                      f"worker{'s' if workers > 1 else ''}: {f['wall_s'] * 1e3:.0f} ms wall "
                      f"(median of {f['n_rep']}, best {f['best_s'] * 1e3:.0f} ms; "
                      f"{f['cpu_s'] * 1e3:.0f} ms CPU here), {f['visible']} visible pairs, "
                      f"{f['sampled']} sampled, shadow fraction {f['fraction']:.3f}{exp}; "
                      f"real-time factor {rtf:.2f}x{tgt}; peak RSS {f['rss_mb']:.0f} MB"
                      + ("" if workers == 1 else f", largest worker {f['worker_rss_mb']:.0f} MB"),
                      flush=True)


if __name__ == "__main__":
    main()
