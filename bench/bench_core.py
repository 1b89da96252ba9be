"""Benchmark of the physics core (not a test).  Run from the repo root:

    .venv/bin/python bench/bench_core.py [--quick]

Prints
(a) click level, one single-downlink link at R = 1e7 pairs/s (satellite end
    sat_detector_efficiency = 0.5 -> 5e6 clicks/s; ground end at 45 deg elevation),
    emission through coincidence tables, as a real-time factor on one core: window by
    window with one generator (streams.stream_windows + coincidence.window_coincidences),
    and batched with one generator per window as the graph has them
    (clicks.simulate_windows + coincidence.windows_coincidences, generators included), and
    the floor of the same link in plain numpy (every click drawn, paired by searchsorted);
(b) count level in cell-runs per second (one cell-run = one grid point's
    one-run table and its S), for a whole-Earth 1 deg snapshot and for
    all-visible batches at fixed coincidences per run (tables.sample_budget_tables +
    bell.chsh), and the shadows' Monte Carlo path (pair tables, per-run geometry,
    bell.bell_test) at ~300 coincidences per run;
(c) peak traced memory (tracemalloc) of a streamed pass at click level for
    two pass lengths (1 min and 10 min by default, pair rate --pass-rate-hz,
    default 1e6), showing it does not grow with the pass length.
Single-threaded numpy; timings are best of a few repeats.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from bellshadow_ros.core.config import Config  # noqa: E402
from bellshadow_ros.core.physics import (  # noqa: E402
    bell,
    clicks,
    coincidence,
    rates,
    scenarios,
    streams,
    tables,
)
from bellshadow_ros.core.physics.channel import Hardware, light_time_s  # noqa: E402

R_EARTH_M = 6371e3

#: The coincidence window, the schema's default (bell.coincidence_window_s).
TAU_C_S = Config().bell.coincidence_window_s


def slant_range_m(elevation_rad, altitude_m=500e3):
    """Range to a satellite at ``altitude_m`` seen at ``elevation_rad`` (spherical Earth)."""
    re = R_EARTH_M
    return -re * np.sin(elevation_rad) + np.sqrt((re * np.sin(elevation_rad)) ** 2
                                                 + altitude_m ** 2 + 2 * re * altitude_m)


def bench_click(seconds, t_acq_s, repeats=3):
    hw = Hardware()
    st = bell.Settings.chsh()
    el = np.radians(45.0)
    b = scenarios.single_downlink(slant_range_m(el), np.pi / 2 - el, hw)
    lt = float(light_time_s(slant_range_m(el)))
    n_win = int(round(seconds / t_acq_s))
    link = clicks.LinkState(float(b.eta_a), float(b.eta_b), 0.0, lt, 0.0, 1.5e-5)
    dt = np.inf
    for _ in range(repeats):
        rng = np.random.default_rng(1)
        t0 = time.perf_counter()
        n_clicks = n_coinc = 0
        for w in streams.stream_windows(rng, [link] * n_win, t_acq_s, st, hw.source_rate_hz,
                                       float(b.noise_a_hz), float(b.noise_b_hz)):
            c = coincidence.window_coincidences(rng, w, st, TAU_C_S)
            n_clicks += w.a.times_ps.size + w.b.times_ps.size
            n_coinc += int(c.table.sum())
        dt = min(dt, time.perf_counter() - t0)
    print(f"(a) click level, R = 1e7/s, eta_a = {float(b.eta_a):.2f}, "
          f"eta_b = {float(b.eta_b):.4f}, "
          f"t_acq = {t_acq_s * 1e3:g} ms, window by window: {seconds:g} s simulated in "
          f"{dt:.3f} s -> real-time factor {seconds / dt:.1f}x  "
          f"({n_clicks / seconds / 1e6:.2f} M clicks/s, {n_coinc / seconds:.3g} coincidences/s)")
    # batched: one generator per window (as the graph's window_rng), ~2e5 clicks per batch
    per_batch = max(1, int(2e5 // (n_clicks / n_win)))
    dt_b = np.inf
    for _ in range(repeats):
        root = np.random.default_rng(1)
        t0 = time.perf_counter()
        n_coinc_b = 0
        for k0 in range(0, n_win, per_batch):
            k1 = min(n_win, k0 + per_batch)
            gens = root.spawn(k1 - k0)
            ws = clicks.simulate_windows(gens, [link] * (k1 - k0), t_acq_s, st,
                                         hw.source_rate_hz, float(b.noise_a_hz),
                                         float(b.noise_b_hz), [k * t_acq_s for k in range(k0, k1)])
            for c in coincidence.windows_coincidences(gens, ws, st, TAU_C_S):
                n_coinc_b += int(c.table.sum())
        dt_b = min(dt_b, time.perf_counter() - t0)
    target = "  (target >= 5x)" if t_acq_s <= 1e-3 else ""
    print(f"(a) click level, t_acq = {t_acq_s * 1e3:g} ms, batched ({per_batch} windows per "
          f"call, one generator per window): real-time factor {seconds / dt_b:.1f}x{target}, "
          f"{dt / dt_b:.2f} x window by window  ({n_coinc_b / seconds:.3g} coincidences/s)")
    return seconds / dt, seconds / dt_b


def bench_click_floor(seconds, t_acq_s, factor_batched, repeats=3):
    """The click level's floor: plain numpy on one core for the link of :func:`bench_click`,
    every click's time tag, setting and outcome bit drawn at both ends (pairs thinned by each
    end's efficiency, noise clicks added), and the ends paired by ``searchsorted`` within the
    coincidence window; as many windows a call as the batched core. No physics of the
    correlations: what drawing and pairing the clicks costs, and nothing else."""
    hw = Hardware()
    el = np.radians(45.0)
    b = scenarios.single_downlink(slant_range_m(el), np.pi / 2 - el, hw)
    lt = float(light_time_s(slant_range_m(el)))
    eta_a, eta_b = float(b.eta_a), float(b.eta_b)
    noise_a, noise_b, rate = float(b.noise_a_hz), float(b.noise_b_hz), hw.source_rate_hz
    per_call = max(1, int(2e5 // ((rate * (eta_a + eta_b) + noise_a + noise_b) * t_acq_s)))
    span_s = per_call * t_acq_s
    n_calls = max(1, int(round(seconds / span_s)))

    rate_a = rate * eta_a + noise_a                  # every click at a
    both = rate * eta_a * eta_b / rate_a             # the share of a's clicks that b sees too
    rate_b_alone = rate * eta_b * (1.0 - eta_a) + noise_b

    dt, n_clicks = np.inf, 0
    for _ in range(repeats):
        rng = np.random.default_rng(3)
        t0 = time.perf_counter()
        n_clicks = n_pairs = 0
        for _ in range(n_calls):
            # a's clicks, a Poisson process drawn in order (exponential gaps summed: no sort)
            ta = np.cumsum(rng.exponential(1.0 / rate_a, int(rate_a * span_s * 1.01) + 64))
            ta = ta[ta < span_s]
            paired = ta[rng.random(ta.size) < both] + lt
            alone = np.sort(rng.random(rng.poisson(rate_b_alone * span_s)) * span_s)
            tb = np.sort(np.concatenate([paired, alone]), kind="stable")   # two runs merged
            sa, oa = (rng.integers(0, 2, ta.size, np.uint8) for _ in range(2))
            sb, ob = (rng.integers(0, 2, tb.size, np.uint8) for _ in range(2))
            i = np.clip(np.searchsorted(ta, tb - lt - TAU_C_S / 2), 0, max(ta.size - 1, 0))
            near = np.abs(ta[i] - (tb - lt)) <= TAU_C_S / 2 if ta.size else np.zeros(0, bool)
            np.add.at(np.zeros((2, 2, 2, 2), np.int64), (sa[i[near]], sb[near], oa[i[near]],
                                                        ob[near]), 1)
            n_clicks += ta.size + tb.size
            n_pairs += int(near.sum())
        dt = min(dt, time.perf_counter() - t0)
    sim_s = n_calls * span_s
    floor = sim_s / dt
    print(f"(a) click level floor, t_acq = {t_acq_s * 1e3:g} ms, plain numpy on one core "
          f"(time tags, settings and outcome bits at both ends, paired by searchsorted; "
          f"{per_call} windows a call): real-time factor {floor:.1f}x  "
          f"({n_clicks / sim_s / 1e6:.2f} M clicks/s, {n_pairs / sim_s:.3g} pairs/s); the "
          f"batched core is {factor_batched / floor:.2f} of it (target >= 0.8 on one core)")
    return floor


def bench_counts(repeats=3):
    rng = np.random.default_rng(2)
    st = bell.Settings.chsh()
    hw = Hardware()
    # whole-Earth 1 deg grid, satellite at 500 km over (0, 0): elevation from the central angle
    lat, lon = np.meshgrid(np.radians(np.arange(-89.5, 90, 1.0)),
                           np.radians(np.arange(-179.5, 180, 1.0)), indexing="ij")
    cosg = np.cos(lat) * np.cos(lon)
    gamma = np.arccos(np.clip(cosg, -1, 1))
    rs = R_EARTH_M + 500e3
    rng_m = np.sqrt(R_EARTH_M ** 2 + rs ** 2 - 2 * R_EARTH_M * rs * cosg)
    sin_el = (rs * cosg - R_EARTH_M) / rng_m
    zen = np.pi / 2 - np.arcsin(np.clip(sin_el, -1, 1))
    del gamma
    n_runs = 30
    cases = []
    for t_acq in (0.5e-3, 5e-3):
        b = scenarios.single_downlink(rng_m, zen, hw)
        cases.append((f"whole-Earth 1 deg grid, single downlink, t_acq = {t_acq * 1e3:g} ms",
                      b, t_acq, rng_m.size))
    for n_coinc in (1.0, 30.0, 300.0, 3000.0):
        g = 20000
        eta_b = np.full(g, n_coinc / (1e7 * 0.5 * 1e-3))
        b = rates.LinkBudget(np.full(g, 0.5), eta_b, np.full(g, 100.0), np.full(g, 1100.0), 1.0)
        cases.append((f"all visible, ~{n_coinc:g} coincidences/run", b, 1e-3, g))
    for label, b, t_acq, g in cases:
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            tab = tables.sample_budget_tables(rng, b, t_acq, n_runs, st)
            s, d = bell.chsh(tab, st)
            best = min(best, time.perf_counter() - t0)
        target = "  (target >= 2 M)" if label.endswith("~300 coincidences/run") else ""
        print(f"(b) count level, {label}: {g * n_runs / best / 1e6:.2f} M cell-runs/s"
              f"{target} ({g} points x {n_runs} runs in {best:.3f} s)")
    # the shadows' Monte Carlo path (montecarlo._test): pair tables, geometry moving over
    # the runs (eta_b +-1 % across them), Bell test
    g = 20000
    eta_b = np.full((g, 1), 300.0 / (1e7 * 0.5 * 1e-3)) * np.linspace(0.99, 1.01, n_runs)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        tab = tables.sample_tables(rng, 0.5, eta_b, 100.0, 1100.0, 1e-3, n_runs, st,
                                   per_run=True, pairs=True)
        bell.bell_test(tab, st, 1.0, 1e-3, pairs=True)
        best = min(best, time.perf_counter() - t0)
    print(f"(b) count level, Monte Carlo path (pair tables, per-run geometry, bell_test), "
          f"~300 coincidences/run: {g * n_runs / best / 1e6:.2f} M cell-runs/s "
          f"({g} points x {n_runs} runs in {best:.3f} s)")


def bench_memory(minutes_list, t_acq_s, rate_hz):
    hw = Hardware()
    st = bell.Settings.chsh()

    def link(t_s):  # a pass: elevation rises from 10 deg to 90 deg and sets again
        frac = (t_s % 600.0) / 600.0
        el = np.radians(10.0 + 80.0 * np.sin(np.pi * frac))
        rng_m = slant_range_m(el)
        b = scenarios.single_downlink(rng_m, np.pi / 2 - el, hw)
        return clicks.LinkState(float(b.eta_a), float(b.eta_b), 0.0, float(light_time_s(rng_m)),
                                0.0, 0.0, float(b.noise_a_hz), float(b.noise_b_hz))

    for minutes in minutes_list:
        rng = np.random.default_rng(3)
        n_win = int(round(minutes * 60 / t_acq_s))
        tracemalloc.start()
        t0 = time.perf_counter()
        total = np.zeros((st.n_a, st.n_b, 2, 2), dtype=np.int64)
        for w in streams.stream_windows(rng, link, t_acq_s, st, rate_hz, n_windows=n_win):
            total += coincidence.window_coincidences(rng, w, st, TAU_C_S).table
        dt = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(f"(c) streamed pass of {minutes:g} min at click level (R = {rate_hz:g}/s, "
              f"t_acq = {t_acq_s * 1e3:g} ms, {n_win} windows, {total.sum()} coincidences): "
              f"peak traced memory {peak / 1e6:.1f} MB, {dt:.1f} s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (pass lengths 0.1 and 1 min)")
    ap.add_argument("--pass-rate-hz", type=float, default=1e6,
                    help="pair rate of the streamed pass in (c) (default 1e6 so that the 10-min "
                         "pass takes ~1 min; 1e7 works, ~10x longer)")
    args = ap.parse_args()
    bench_click(0.5 if args.quick else 2.0, 10e-3)
    _, batched = bench_click(0.2 if args.quick else 0.5, 1e-3)
    bench_click_floor(0.2 if args.quick else 0.5, 1e-3, batched)
    bench_counts()
    bench_memory((0.1, 1.0) if args.quick else (1.0, 10.0), 10e-3, args.pass_rate_hz)


if __name__ == "__main__":
    main()
