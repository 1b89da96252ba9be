"""Shadow tasks in worker processes: the same shadow for any number of workers.

A snapshot's (satellite, cell) pairs are cut into tasks, each with its own generator spawned
from the caller's; tasks run in this process and in a spawn-started pool whose workers die
with their parent.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

import numpy as np

from ..physics.scenarios import CONSTELLATION, SWAP
from ..procs import die_with_parent
from .montecarlo import evaluate_pairs
from .params import TABULATED
from .passlaw import table_for
from .swaplaw import swap_table_for

_POOLS = {}


def _pool(workers):
    """A process pool of ``workers`` (started once, with the spawn method: workers import only
    this package's core, never the caller's ROS state)."""
    ex = _POOLS.get(workers)
    if ex is None:
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                 initializer=_worker_init, initargs=(os.getpid(),))
        _POOLS[workers] = ex
    return ex


def _worker_init(parent_pid):
    """In a pool worker: die with the process that started the pool, even if it is killed."""
    die_with_parent()
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)


def _evaluate_task(args):
    return evaluate_pairs(*args)


def evaluate_in_tasks(rng, scenario, p, sat_pos, sat_vel, cell_pos, cell_lat_deg,
                       cell_lon_deg, ref=None, ref_index=None, groups=None):
    """:func:`evaluate_pairs` in tasks of about ``p.pairs_per_task`` pairs, each with its own
    generator spawned from ``rng``, run in ``p.workers`` processes; same result for any
    number of workers.  Task ``k`` of ``n`` takes every ``n``-th pair from the ``k``-th, so
    every task holds a like share of each satellite's costly and cheap cells; the number of
    tasks is even, so two workers share them evenly.

    ``groups``: ``[(generator, n_pairs), ...]`` covering the pairs in order (one per
    satellite): each group is cut into tasks on its own, with generators spawned from its
    own, so a group's draws do not depend on the other groups (``rng`` is then unused).
    """
    n = sat_pos.shape[0]
    if p.engine == TABULATED and n:      # built once, here (not in every worker)
        (swap_table_for if scenario in (SWAP, CONSTELLATION) else table_for)(
            int(p.n_runs), float(p.n_sigma))
    if groups is None:
        groups = [(rng, n)]
    if sum(size for _, size in groups) != n:
        raise ValueError(f"groups cover {sum(size for _, size in groups)} pairs of {n}")
    rngs, take = [], []
    lo = 0
    for g_rng, size in groups:
        n_tasks = max(1, -(-size // int(p.pairs_per_task)))
        n_tasks += n_tasks % 2 if size > n_tasks else 0
        rngs += g_rng.spawn(n_tasks)
        take += [slice(lo + k, lo + size, n_tasks) for k in range(n_tasks)]
        lo += size
    n_tasks = len(take)
    c = np.ascontiguousarray
    tasks = [(rngs[k], scenario, p, c(sat_pos[sl]), c(sat_vel[sl]), c(cell_pos[sl]),
              c(cell_lat_deg[sl]), c(cell_lon_deg[sl]), ref,
              None if ref_index is None else c(ref_index[sl]))
             for k, sl in enumerate(take)]
    if int(p.workers) > 1 and n_tasks > 1:
        results = run_tasks(_evaluate_task, tasks, int(p.workers))
    else:
        results = [_evaluate_task(t) for t in tasks]
    out = {}
    if not results:
        return {}
    for key, first in results[0].items():
        arr = np.empty((n,) + first.shape[1:], dtype=first.dtype)
        for sl, r in zip(take, results):
            arr[sl] = r[key]
        out[key] = arr
    return out


def run_tasks(fn, tasks, workers):
    """``[fn(t) for t in tasks]``, in order: ``workers - 1`` pool processes take tasks from the
    end while this process works through them from the start, until they meet (``fn``: a
    module-level function). A worker that dies raises ``RuntimeError``; the pool is then
    restarted on the next call."""
    try:
        return _run_tasks(fn, tasks, workers)
    except BrokenProcessPool as e:
        _POOLS.pop(int(workers) - 1, None)
        raise RuntimeError(f"a shadow worker process died ({e}); the pool is restarted "
                           "on the next call") from e


def _run_tasks(fn, tasks, workers):
    pool = _pool(workers - 1)
    out = [None] * len(tasks)
    pending = {}
    lo, hi = 0, len(tasks) - 1
    while lo <= hi:
        if len(pending) < 2 * (workers - 1):
            pending[pool.submit(fn, tasks[hi])] = hi
            hi -= 1
            continue
        out[lo] = fn(tasks[lo])
        lo += 1
        for f in [f for f in pending if f.done()]:
            out[pending.pop(f)] = f.result()
    for f, k in pending.items():
        out[k] = f.result()
    return out

