"""``bellshadow reproduce``: the paper's result figures, one module each (docs/physics.md §8).

:data:`FIGURES` lists them in the paper's order, by name (the paper's LaTeX label without
``fig:``, or our own name for a figure beyond the paper).  :func:`run` makes one:
its PNG, its JSON (every plotted number and its parameters) and, where a globe or map is the
natural view, an ``.rrd``; :mod:`.report` turns a directory of JSONs into REPRODUCTION.md.
"""

from __future__ import annotations

import importlib
import time

from .common import Context, Figure, Statement

#: name -> module (in this package), in the paper's order; the last ones go beyond the paper.
FIGURES = {
    "single_shadow": "single_shadow",
    "dd_shadow": "dd_shadow",
    "CHSHstds": "chsh_series",
    "CHSHvEbit": "chsh_ebit",
    "3x3": "three_by_three",
    "dd_asym_noise": "asym_noise",
    "NYC_qkd_network": "qkd_network",
    "QBER_vs_Bell": "qber_vs_bell",
    "secure_precision_shadow": "secure_precision",
    "q_net_compare": "swap_compare",
    "q_net_compare_constellation": "constellation",
    "sun_background": "sun_background",
}

__all__ = ["Context", "FIGURES", "Figure", "Statement", "figure_module", "load_figure", "run",
           "run_many"]


def figure_module(name: str):
    """The module that makes figure ``name`` (ValueError naming the known ones)."""
    if name not in FIGURES:
        raise ValueError(f"unknown figure {name!r} (known: {', '.join(FIGURES)})")
    return importlib.import_module(f"{__name__}.{FIGURES[name]}")


def run(name: str, ctx: Context) -> Figure:
    """Make figure ``name`` in ``ctx`` and write its files; the result carries its wall time
    in ``params['wall_s']``."""
    mod = figure_module(name)
    t0 = time.perf_counter()
    fig = mod.make(ctx)
    fig.params["wall_s"] = round(time.perf_counter() - t0, 2)
    if not fig.files:
        ctx.save(fig)
    else:
        ctx.write_json(fig)
    return fig


def run_many(names, ctx: Context, jobs: int = 1):
    """Make the figures ``names`` (as :func:`run`), ``jobs`` at a time in worker processes;
    yields each :class:`Figure` in the order of ``names``. Every figure draws from its own
    seeded generators (:meth:`Context.rng`), so the files do not depend on ``jobs``."""
    if jobs <= 1 or len(names) <= 1:
        for name in names:
            yield run(name, ctx)
        return
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=min(jobs, len(names))) as pool:
        futures = [pool.submit(run, name, ctx) for name in names]
        for fut in futures:
            yield fut.result()


def load_figure(out_dir: str, name: str) -> Figure:
    """The :class:`Figure` a run wrote to ``out_dir/<name>.json`` (its ``data`` as JSON gives
    it: lists, and None where a value was NaN)."""
    import json
    import os
    with open(os.path.join(out_dir, f"{name}.json"), encoding="utf-8") as f:
        d = json.load(f)
    d["statements"] = [Statement(**s) for s in d.get("statements", [])]
    return Figure(**d)
