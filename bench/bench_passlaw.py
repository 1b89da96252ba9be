"""Benchmark (not a test): how close the normal-regime pass probability is to the count
sampler's law, and how fast each gives a cell's P(pass).

    python bench/bench_passlaw.py [--tests 20000] [--n-runs 30] [--n-sigma 1]
    bellshadow bench passlaw

For each ``lam`` (expected coincidences per CHSH setting pair and run) it finds the
correlators ``c`` where :func:`pass_probability_normal` is 0.1, 0.5 and 0.9, estimates P(pass)
there from ``--tests`` Monte Carlo tests (:func:`pass_probability_monte_carlo`, the shadows'
verdict on Poisson pair tables), and prints the largest difference and its size in standard
errors; the same for the tabulated pass probability (:func:`pass_probability` with the
shipped table, the tabulated engine's law) at the correlators where it is 0.1, 0.5 and 0.9.
Then the rate of each: cells per second of the normal formula and of the table over a
million cells, cell-runs per second of the Monte Carlo. Prints numbers; never passes or
fails.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402
from scipy import optimize  # noqa: E402

from bellshadow_ros.core.shadow.passlaw import (  # noqa: E402
    pass_probability,
    pass_probability_monte_carlo,
    pass_probability_normal,
    table_for,
)

LAMS = (3.0, 5.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)


def accuracy(rng, n_runs, n_sigma, n_tests, law="normal"):
    table = table_for(n_runs, n_sigma) if law == "tabulated" else None
    print(f"{law} vs Monte Carlo ({n_tests} tests a point), n_runs {n_runs}, "
          f"n_sigma {n_sigma:g}:")

    def prob(lam, c):
        if table is None:
            return float(pass_probability_normal(lam, c, n_runs, n_sigma))
        return float(pass_probability(lam, c, table))
    for lam in LAMS:
        worst = (0.0, 0.0, None)
        cols = []
        for target in (0.1, 0.5, 0.9):
            f = lambda c, t=target: prob(lam, c) - t
            try:
                c = optimize.brentq(f, 0.0, 1.0 - 1e-9)
            except ValueError:
                cols.append(f"P={target:.1f}: never")
                continue
            p, se = pass_probability_monte_carlo(rng, lam, c, n_runs, n_sigma, n_tests)
            cols.append(f"P={target:.1f} at c={c:.4f}: MC {p:.3f}")
            if abs(target - p) > abs(worst[0]):
                worst = (target - p, (target - p) / se, c)
        line = "; ".join(cols)
        tail = (f"; largest error {worst[0]:+.3f} ({worst[1]:+.1f} s.e.)"
                if worst[2] is not None else "")
        print(f"  lam {lam:6g}: {line}{tail}", flush=True)


def speed(rng, n_runs, n_sigma):
    n = 1_000_000
    lam = 10 ** rng.uniform(0.5, 4.0, n)
    c = rng.uniform(0.4, 0.75, n)
    pass_probability_normal(lam[:10], c[:10], n_runs, n_sigma)     # the tail table, once
    t0 = time.perf_counter()
    pass_probability_normal(lam, c, n_runs, n_sigma)
    dt = time.perf_counter() - t0
    table = table_for(n_runs, n_sigma)
    pass_probability(lam[:10], c[:10], table)
    t0 = time.perf_counter()
    pass_probability(lam, c, table)
    dt_tab = time.perf_counter() - t0
    m = 20000
    t0 = time.perf_counter()
    pass_probability_monte_carlo(rng, 300.0, 0.55, n_runs, n_sigma, m)
    dt_mc = time.perf_counter() - t0
    print(f"speed: normal regime {n / dt / 1e6:.2f} M cells/s, table {n / dt_tab / 1e6:.2f} M "
          f"cells/s (one P each); Monte Carlo "
          f"{m * n_runs / dt_mc / 1e6:.2f} M cell-runs/s ({m / dt_mc / 1e3:.0f} k tests/s "
          f"of {n_runs} runs); ratio {n / dt / (m / dt_mc):.0f} cells per test-equivalent",
          flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tests", type=int, default=20000)
    ap.add_argument("--n-runs", type=int, default=30)
    ap.add_argument("--n-sigma", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=12)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    accuracy(rng, args.n_runs, args.n_sigma, args.tests)
    accuracy(rng, args.n_runs, args.n_sigma, args.tests, "tabulated")
    speed(rng, args.n_runs, args.n_sigma)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
