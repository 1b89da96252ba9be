"""Benchmark: one whole-Earth single-downlink shadow snapshot of the paper's 10-satellite ring.

    python bench/bench_shadows.py            # 1 deg and 0.25 deg, lat/lon and equal-area grids
    python bench/bench_shadows.py 1.0 0.5    # chosen grid steps

Polar ring of 10 satellites at 500 km, Table I hardware, 1 kHz background, 100 Hz dark
counts, t_acq = 1 ms, 30 runs, 1 sigma, physical accidentals, CHSH settings.  Prints the wall
time of one snapshot (all 10 shadows) per grid step, in this process (workers = 1) and in as
many worker processes as the machine has cores (the same shadows: ShadowParams.workers), the
(satellite, cell) pairs visible and sampled, the peak resident memory of this process, and
the real-time factor (from the wall time; on a shared machine the CPU time printed beside it
is the steadier number for one worker) when the ring's shadows are updated every sim second
(sim seconds per wall second = 1 s / snapshot time).
"""

import os
import resource
import sys
import time

# As in the shadow node's process (bellshadow_ros.launcher.node_env): one BLAS thread.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bellshadow_ros.core.earth.grid import make_grid  # noqa: E402
from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale  # noqa: E402
from bellshadow_ros.core.shadow import ShadowParams, compute_shadows  # noqa: E402


def main(steps, kinds=("latlon", "equal_area")):
    c = Constellation(polar_ring(10, 500e3, "2026-06-21T00:00:00Z"))
    ts = timescale()
    cores = os.cpu_count() or 1
    rng = np.random.default_rng(20261212)
    for step, kind in [(s, k) for s in steps for k in kinds]:
        t0 = time.perf_counter()
        grid = make_grid(step, kind)
        t_grid = time.perf_counter() - t0
        n_rep = 5 if step >= 1.0 else 1
        for workers in sorted({1, cores}):
            params = ShadowParams(workers=workers)
            if workers > 1:  # start the pool outside the timing
                st = c.at(ts.utc(2026, 6, 21, 0, 0, 0.0))
                compute_shadows(rng, "single_downlink", st.ids, st.position_ecef_m,
                                st.velocity_ecef_mps, 0, make_grid(2.0, kind), params)
            times, cpu = [], []
            for k in range(n_rep):
                st = c.at(ts.utc(2026, 6, 21, 0, 0, 60.0 * k))
                t0, c0 = time.perf_counter(), time.process_time()
                out = compute_shadows(rng, "single_downlink", st.ids, st.position_ecef_m,
                                      st.velocity_ecef_mps, 0, grid, params)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            wall = float(np.median(times))
            visible = sum(s.cells.size for s in out)
            sampled = sum(int(s.sampled.sum()) for s in out)
            area = np.mean([s.fraction for s in out])
            rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"{step:g} deg {kind} grid ({len(grid)} cells, built in {t_grid:.2f} s), "
                  f"{workers} worker{'s' if workers > 1 else ''}: {wall * 1e3:.0f} ms wall, "
                  f"{np.median(cpu) * 1e3:.0f} ms CPU here per 10-satellite snapshot (median "
                  f"of {n_rep}, best {min(times) * 1e3:.0f} ms wall; {visible} visible pairs, "
                  f"{sampled} sampled x 30 runs; mean shadow fraction {area:.3f}); real-time "
                  f"factor at 1 update per sim second: {1.0 / wall:.2f}x; peak RSS {rss_mb:.0f} MB",
                  flush=True)


if __name__ == "__main__":
    main([float(a) for a in sys.argv[1:]] or [1.0, 0.25])
