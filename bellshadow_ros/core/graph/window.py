"""One window of one link at count or click level, reproducible from (seed, link, window).

:func:`count_window`, :func:`click_window`, :func:`coincide_window`: the physics is in
:mod:`..physics.tables`, :mod:`..physics.clicks` and :mod:`..physics.coincidence`; each
window's generator comes from :func:`.schedule.window_rng`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..config.schema import Bell
from ..physics.bell import Settings
from ..physics.clicks import light_time_offset_ps, simulate_window
from ..physics.coincidence import find_coincidences
from ..physics.rates import SwapBudget, cell_means, coincidence_rates
from ..physics.tables import sample_swap_tables
from .link_state import WindowLink
from .schedule import (
    STREAM_COINCIDE,
    STREAM_EMIT,
    WindowSchedule,
    schedule_from_config,
    stable_hash,
    window_rng,
)
from .seeds import WindowGenerators, pcg64_seeds


# ----------------------------------------------------------------------------- one window
class CountWindow(NamedTuple):
    """Count-level result of one window."""
    table: np.ndarray           # int64 (nA, nB, 2, 2)
    singles_a: int
    singles_b: int
    accidentals_expected: float


@dataclass(frozen=True)
class PhysicsParams:
    """The ``bell`` / ``hardware`` numbers a window needs; its ``t_acq_s`` is the
    ``schedule``'s window length (one home: the two cannot disagree)."""
    schedule: WindowSchedule
    source_rate_hz: float
    coincidence_window_s: float
    accidental_model: str = Bell.model_fields["accidental_model"].default

    @classmethod
    def from_config(cls, cfg: dict, schedule: WindowSchedule | None = None) -> "PhysicsParams":
        """From a loaded config; ``schedule`` default: the config's
        (:func:`.schedule.schedule_from_config`)."""
        return cls(schedule if schedule is not None else schedule_from_config(cfg),
                   cfg["hardware"]["source_rate_hz"], cfg["bell"]["coincidence_window_s"],
                   cfg["bell"]["accidental_model"])

    @property
    def t_acq_s(self) -> float:
        """The acquisition time of a window, s (the schedule's)."""
        return self.schedule.t_acq_s


def expected_accidentals(singles_a, singles_b, coincidence_window_s, t_acq_s) -> float:
    """Accidental coincidences expected from the singles of a window: ``S_A S_B tau_c / t_acq``."""
    if t_acq_s <= 0:
        return 0.0
    return float(singles_a) * float(singles_b) * coincidence_window_s / t_acq_s


def count_window(seed, link_id, k, wl: WindowLink, settings: Settings, p: PhysicsParams):
    """One window at count level; a :class:`CountWindow`.

    Single links: each cell ``Poisson(counts.cell_means)`` (the law of
    :func:`counts.sample_tables`); swap links: :func:`counts.sample_swap_tables`.

    Singles are drawn after the table, from the same window generator (Poisson of the rates).
    """
    rng = window_rng(seed, link_id, k, STREAM_EMIT)
    b = wl.budget
    if isinstance(b, SwapBudget):
        table = sample_swap_tables(rng, b, p.t_acq_s, 1, settings, p.source_rate_hz,
                                   p.coincidence_window_s, p.accidental_model)[0]
        rates_a = coincidence_rates(b.a.eta_a, b.a.eta_b, b.a.noise_a_hz, b.a.noise_b_hz,
                                    p.source_rate_hz, p.coincidence_window_s, p.accidental_model)
        rates_b = coincidence_rates(b.b.eta_a, b.b.eta_b, b.b.noise_a_hz, b.b.noise_b_hz,
                                    p.source_rate_hz, p.coincidence_window_s, p.accidental_model)
        sa, sb = float(rates_a.singles_b_hz), float(rates_b.singles_b_hz)
    else:
        # one window: every cell Poisson with its mean (counts.cell_means), drawn at once --
        # the law of counts.sample_tables, without its batching machinery
        r = coincidence_rates(b.eta_a, b.eta_b, b.noise_a_hz, b.noise_b_hz, p.source_rate_hz,
                              p.coincidence_window_s, p.accidental_model)
        means = cell_means(float(r.true_hz) * p.t_acq_s, float(r.accidental_hz) * p.t_acq_s,
                           settings, b.visibility)
        table = rng.poisson(means).astype(np.int64)
        sa, sb = float(r.singles_a_hz), float(r.singles_b_hz)
    n_a = int(rng.poisson(sa * p.t_acq_s))
    n_b = int(rng.poisson(sb * p.t_acq_s))
    return CountWindow(table, n_a, n_b,
                       expected_accidentals(n_a, n_b, p.coincidence_window_s, p.t_acq_s))


def count_windows(seed, link_id, ks, wls, settings: Settings, p: PhysicsParams) -> list:
    """:func:`count_window` of windows ``ks`` of one link (``wls``: their
    :class:`WindowLink`), the same results: the rates and cell means of the single links'
    windows are computed as arrays at once (element by element the same arithmetic), each
    window's draws from its own generator."""
    single = [i for i, wl in enumerate(wls) if not isinstance(wl.budget, SwapBudget)]
    vis = {float(wls[i].budget.visibility) for i in single}
    if len(single) < 2 or len(vis) != 1:
        return [count_window(seed, link_id, k, wl, settings, p) for k, wl in zip(ks, wls)]
    out = [None] * len(ks)
    b = [wls[i].budget for i in single]
    r = coincidence_rates(np.array([x.eta_a for x in b], float),
                          np.array([x.eta_b for x in b], float),
                          np.array([x.noise_a_hz for x in b], float),
                          np.array([x.noise_b_hz for x in b], float),
                          p.source_rate_hz, p.coincidence_window_s, p.accidental_model)
    true_hz, acc_hz = np.broadcast_to(r.true_hz, len(b)), np.broadcast_to(r.accidental_hz,
                                                                           len(b))
    means = cell_means(np.array([float(x) * p.t_acq_s for x in true_hz]),
                       np.array([float(x) * p.t_acq_s for x in acc_hz]), settings, vis.pop())
    singles_a = np.broadcast_to(r.singles_a_hz, len(b))
    singles_b = np.broadcast_to(r.singles_b_hz, len(b))
    states = pcg64_seeds(seed, stable_hash(link_id), [int(ks[i]) for i in single], STREAM_EMIT)
    gens = WindowGenerators()           # window_rng's generators, seeded at once (.seeds)
    for j, i in enumerate(single):
        rng = gens.at(states[j])
        table = rng.poisson(means[j]).astype(np.int64)
        n_a = int(rng.poisson(float(singles_a[j]) * p.t_acq_s))
        n_b = int(rng.poisson(float(singles_b[j]) * p.t_acq_s))
        out[i] = CountWindow(table, n_a, n_b,
                             expected_accidentals(n_a, n_b, p.coincidence_window_s, p.t_acq_s))
    for i, (k, wl) in enumerate(zip(ks, wls)):
        if out[i] is None:
            out[i] = count_window(seed, link_id, k, wl, settings, p)
    return out


def click_window(seed, link_id, k, wl: WindowLink, settings: Settings, p: PhysicsParams):
    """One window at click level (:func:`clicks.simulate_window`), time tags in ps since the
    window start; a :class:`clicks.Window`."""
    b = wl.budget
    if isinstance(b, SwapBudget):
        raise ValueError(f"{link_id}: swap links run at count level only")
    rng = window_rng(seed, link_id, k, STREAM_EMIT)
    return simulate_window(rng, b.eta_a, b.eta_b, p.t_acq_s, settings, p.source_rate_hz,
                           b.noise_a_hz, b.noise_b_hz, 0.0, wl.light_time_a_s, wl.light_time_b_s,
                           wl.light_time_rate_a, wl.light_time_rate_b, visibility=b.visibility)


def coincide_window(seed, link_id, k, end_a, end_b, settings: Settings,
                    coincidence_window_s: float):
    """Coincidences of one window from both ends' clicks; a :class:`coincidence.Coincidences`.

    ``end_a`` / ``end_b``: ``(times_ps, setting, outcome, light_time_s, light_time_rate)`` with
    times in ps since the window start.  Multi-click outcomes come from the window's
    ``STREAM_COINCIDE`` generator.
    """
    ta, sa, oa, lta, lra = end_a
    tb, sb, ob, ltb, lrb = end_b
    off_a = light_time_offset_ps(ta, 0.0, lta, lra)
    off_b = light_time_offset_ps(tb, 0.0, ltb, lrb)
    rng = window_rng(seed, link_id, k, STREAM_COINCIDE)
    return find_coincidences(rng, ta, sa, oa, tb, sb, ob, coincidence_window_s, settings.n_a,
                             settings.n_b, off_a, off_b)
