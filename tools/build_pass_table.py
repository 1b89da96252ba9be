"""Build the pass-probability table shipped with the package (docs/physics.md 4.1).

    python tools/build_pass_table.py [--n-runs 30] [--n-sigma 1] [--n-tests 8000] [--swap]

Writes ``bellshadow_ros/core/shadow/data/pass_n<runs>_sigma<k>.npz`` (``--swap``:
``swap_n<runs>_sigma<k>.npz``, 3000 tests an entry by default) from the table's own seed
(:func:`bellshadow_ros.core.shadow.passlaw.table_seed`, ``swaplaw.swap_table_seed``), so a
rebuild gives the same file. The shipped pass tables (30 runs at 1, 2 and 3 sigma,
``passlaw.SHIPPED``) take about 6 CPU minutes each (the 2 sigma one: 337 s user + 43 s
system on one core); run it niced on a shared machine::

    nice -n 10 python tools/build_pass_table.py --n-runs 30 --n-sigma 3
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bellshadow_ros.core.shadow import passlaw, swaplaw  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-runs", type=int, default=30)
    ap.add_argument("--n-sigma", type=float, default=1.0)
    ap.add_argument("--n-tests", type=int, default=None)
    ap.add_argument("--swap", action="store_true", help="the swap table (swaplaw)")
    a = ap.parse_args()
    t0 = time.perf_counter()

    def progress(done, total):
        print(f"row {done}/{total} ({time.perf_counter() - t0:.0f} s)", flush=True)
    if a.swap:
        t = swaplaw.SwapPassTable.build(swaplaw.swap_table_seed(a.n_runs, a.n_sigma), a.n_runs,
                                        a.n_sigma, n_tests=a.n_tests or swaplaw.SWAP_N_TESTS,
                                        progress=progress)
        out = passlaw._DATA / swaplaw.swap_table_file_name(a.n_runs, a.n_sigma)
    else:
        t = passlaw.PassTable.build(passlaw.table_seed(a.n_runs, a.n_sigma), a.n_runs,
                                    a.n_sigma, n_tests=a.n_tests or passlaw.SHIPPED_N_TESTS,
                                    progress=progress)
        out = passlaw._DATA / passlaw.table_file_name(a.n_runs, a.n_sigma)
    out.parent.mkdir(parents=True, exist_ok=True)
    t.save(out)
    print(f"wrote {out.name}: {' x '.join(map(str, t.p.shape))} entries, {t.n_tests} tests "
          f"each, in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
