"""The window generators of the count plane: ``default_rng([seed, h, k, stream])`` one window
at a time against :mod:`bellshadow_ros.core.graph.seeds` (the hash of many windows as numpy
columns, one PCG64 set to each state), alone and with a count window's draws (a 2 x 4 table
of 2 x 2 cells and two singles: 18 Poisson means).

    python bench/bench_window_seeds.py [--windows N] [--repeat R]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from bellshadow_ros.core.graph.seeds import WindowGenerators, pcg64_seeds  # noqa: E402


def best_of(repeat, fn) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    r = np.random.default_rng(1)
    hashes = r.integers(0, 2**63, a.windows, dtype=np.uint64)
    k, seed = 123456, 4242
    lam = r.uniform(0.05, 40.0, 18)
    gens = WindowGenerators()

    def one_by_one(draw):
        for h in hashes.tolist():
            g = np.random.default_rng([seed, h, k, 0])
            if draw:
                g.poisson(lam)

    def at_once(draw):
        for st in pcg64_seeds(seed, hashes, k, 0):
            g = gens.at(st)
            if draw:
                g.poisson(lam)
    n = a.windows
    for draw in (False, True):
        t1 = best_of(a.repeat, lambda: one_by_one(draw))
        t2 = best_of(a.repeat, lambda: at_once(draw))
        what = "generator and 18 Poisson draws" if draw else "generator only"
        print(f"{what}, {n} windows: default_rng {t1 / n * 1e6:.2f} us a window, "
              f"seeds at once {t2 / n * 1e6:.2f} us a window, {t1 / t2:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
