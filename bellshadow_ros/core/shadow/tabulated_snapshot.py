"""The tabulated engine's snapshot: every satellite's cells, their pass probability, a draw each.

For the scenarios of one link per cell (:data:`SCENARIOS`) no table is drawn, so nothing needs
the per-run budgets of the Monte Carlo (:mod:`.montecarlo`): each cell's budget is taken once,
at the middle of the test (``n_runs t_acq / 2`` after the instant; the mean over the runs of
the Monte Carlo's linear spread, to second order in the satellite's motion), satellite by
satellite, on the grid's own arrays. Per satellite, in this process or in a worker
(satellites split in :attr:`ShadowParams.workers` groups; a worker rebuilds the grid from its
step and kind): visible cells, geometry, budget (:func:`.budget.scenario_budget`), prescreen
(:func:`.budget.pass_probability_bound`), and the sampled cells' pass probability and
expected coincidences (:func:`.tabulated.tabulated_cells`). Then in this process each
satellite's verdicts, one uniform per sampled cell from its own generator, so the shadows do
not depend on the number of workers.
"""

from __future__ import annotations

import numpy as np

from ..earth.grid import Grid, shared_grid
from ..earth.visibility import visible_cells_band
from ..physics.rates import LinkBudget, SwapBudget, coincidence_rates
from ..physics.scenarios import (
    DOUBLE_DOWNLINK,
    QBER,
    REFERENCED,
    SINGLE_DOWNLINK,
    SINGLE_UPLINK,
    SWAP,
)
from .budget import (
    Ends,
    pair_geometry,
    pass_probability_bound,
    scenario_budget,
    sun_backgrounds,
    zenith,
)
from .params import ASYMPTOTIC, TABULATED, ShadowParams
from .passlaw import table_for
from .swaplaw import swap_table_for
from .tabulated import asymptotic_cells, tabulated_cells

#: Scenarios this path computes; the others go through the tasks of :mod:`.parallel` (the
#: constellation's routes, the QCS scenarios with their precision mask).
SCENARIOS = (SINGLE_DOWNLINK, SINGLE_UPLINK, DOUBLE_DOWNLINK, QBER, SWAP)


def _rows(b, idx):
    """Rows ``idx`` of a budget (or its rates) of (n, 1) arrays (scalars kept; a swap's two
    links)."""
    if isinstance(b, SwapBudget):
        sp = np.asarray(b.swap_probability)
        return SwapBudget(_rows(b.a, idx), _rows(b.b, idx), sp[idx] if sp.ndim == 2 else sp)
    return type(b)(*(x[idx] if np.ndim(x) == 2 else x for x in b))


def satellite_cells(scenario, p: ShadowParams, grid: Grid, sat_pos, sat_vel, ref=None) -> dict:
    """One satellite's ``cells`` (visible), and over them ``pass_probability``,
    ``coincidences_per_run``, ``sampled``, and with the asymptotic engine ``s_mean``,
    ``s_sigma``, ``qber``; ``ref``: the resolved reference of a referenced scenario."""
    t_mid = np.array([0.5 * int(p.n_runs) * p.t_acq_s])
    cells, rng_m, el = visible_cells_band(grid, sat_pos, p.ground.elevation_mask_deg,
                                          geometry_at=sat_pos + sat_vel * t_mid[0])
    n = cells.size
    rng_m, el = rng_m[:, None], el[:, None]
    ends = Ends(rng_m, zenith(el, p.ground))
    ref_end = None
    if p.sun_direction_ecef is not None:
        bg, bg_ref = sun_backgrounds(p, grid.up[cells], ref if scenario in REFERENCED else None)
        ends.cell_background_rate_hz = bg
        if bg_ref is not None:
            ends.ref_background_rate_hz = np.broadcast_to(bg_ref, (n, 1))
    if scenario in REFERENCED:
        r_rng, r_el, _ = pair_geometry(sat_pos[None, :], sat_vel[None, :], ref.position_m[None],
                                       ref.enu[None], t_mid)
        ends.ref_range_m = np.broadcast_to(r_rng, (n, 1))
        ends.ref_zenith_rad = np.broadcast_to(zenith(r_el, ref.end), (n, 1))
        ref_end = ref.end
    b = scenario_budget(scenario, p, ends, ref_end)
    rates = None
    if isinstance(b, LinkBudget):     # one link: its rates serve the bound and the law
        rates = coincidence_rates(b.eta_a, b.eta_b, b.noise_a_hz, b.noise_b_hz,
                                  p.hardware.source_rate_hz, p.coincidence_window_s,
                                  p.accidental_model)
    sampled = pass_probability_bound(scenario, p, b, rates) >= p.skip_below_probability
    idx = np.flatnonzero(sampled)
    out = {"cells": cells, "sampled": sampled, "pass_probability": np.zeros(n),
           "coincidences_per_run": np.full(n, np.nan)}
    if p.engine == ASYMPTOTIC:       # the tabulated engine has no S: NaN, made by the caller
        for k in ("s_mean", "s_sigma", "qber"):
            out[k] = np.full(n, np.nan)
    if not idx.size:
        return out
    n_sigma = p.n_sigma          # the scenario's (ShadowParams.for_scenario)
    if p.engine == ASYMPTOTIC:
        a = asymptotic_cells(scenario, p, _rows(b, idx), n_sigma)
        out["pass_probability"][idx] = a.pop("passed")
        for k, v in a.items():
            out[k][idx] = v
    else:
        out["pass_probability"][idx], out["coincidences_per_run"][idx] = tabulated_cells(
            scenario, p, _rows(b, idx), n_sigma, None if rates is None else _rows(rates, idx))
    return out


def _task(args):
    scenario, p, step_deg, kind, sat_pos, sat_vel, refs = args
    grid = shared_grid(step_deg, kind)
    return [satellite_cells(scenario, p, grid, sat_pos[k], sat_vel[k], refs[k])
            for k in range(sat_pos.shape[0])]


def tabulated_satellites(scenario, p: ShadowParams, grid: Grid, sat_pos, sat_vel, refs):
    """:func:`satellite_cells` of every satellite, in ``p.workers`` processes (groups of
    satellites, each worker with its own copy of the grid)."""
    n_sat = sat_pos.shape[0]
    refs = refs if refs is not None else [None] * n_sat
    if p.engine == TABULATED:             # built once, here (not in every worker)
        (swap_table_for if scenario == SWAP else table_for)(int(p.n_runs), float(p.n_sigma))
    workers = min(int(p.workers), n_sat)
    if workers <= 1:
        return [satellite_cells(scenario, p, grid, sat_pos[k], sat_vel[k], refs[k])
                for k in range(n_sat)]
    from .parallel import run_tasks
    groups = np.array_split(np.arange(n_sat), min(n_sat, 8 * workers))
    tasks = [(scenario, p, grid.step_deg, grid.kind, sat_pos[g], sat_vel[g],
              [refs[k] for k in g]) for g in groups if g.size]
    return [r for rs in run_tasks(_task, tasks, workers) for r in rs]


def draw_verdicts(rngs, per_sat):
    """Each satellite's verdicts: one uniform per sampled cell from its own generator, below
    its pass probability (0 or 1 with the asymptotic engine: its verdict)."""
    out = []
    for g, c in zip(rngs, per_sat):
        prob = c["pass_probability"]
        passed = np.zeros(prob.size, bool)
        idx = np.flatnonzero(c["sampled"])
        passed[idx] = g.random(idx.size) < prob[idx]
        out.append(passed)
    return out
