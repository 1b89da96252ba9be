"""Coincidence finder on plain arrays of clicks (docs/physics.md §3).

Works on what a time tagger emits, so real hardware data can be fed in:
per end sorted int64 time tags (ps), setting indices, outcomes +1/-1.
The light-time offsets (scalar or one per click) are removed, then the
clicks are merged, paired and counted by the law of :mod:`.click_pairing`
(multi-click outcomes drawn from ``rng``).

:func:`windows_coincidences` searches several windows of :mod:`.clicks` at once, each
exactly as :func:`window_coincidences` would (each window's own generator);
:func:`find_coincidences` and :func:`window_coincidences` are batches of one.
"""

from __future__ import annotations

from itertools import accumulate

import numpy as np

from ..units import PS_PER_S
from .click_pairing import Coincidences, EndSegments, later_clicks, merged, pair_windows
from .click_records import (
    Window,
    light_time_offset_ps,
    offsets_ps,
    simulated_n_settings,
    start_ps,
)
from .randbits import random_outcomes
from .scratch import scratch

__all__ = ["Coincidences", "find_coincidences", "merge_multi_clicks", "window_coincidences",
           "windows_coincidences"]


def _check_end(name, times_ps, setting, outcome, n_settings):
    """Validated ``(times int64, setting, outcome, diff(times))`` of one end."""
    t = np.asarray(times_ps)
    s = np.asarray(setting)
    o = np.asarray(outcome)
    if t.ndim != 1 or s.shape != t.shape or o.shape != t.shape:
        raise ValueError(f"times_{name}_ps, setting_{name}, outcome_{name} must be 1-d arrays of "
                         f"equal length, got {t.shape}, {s.shape}, {o.shape}")
    if t.dtype.kind not in "iu":
        if t.dtype.kind in "fc" and np.isnan(t).any():
            raise ValueError(f"times_{name}_ps contains NaN")
        raise ValueError(f"times_{name}_ps must be integer picoseconds")
    t = t.astype(np.int64, copy=False)
    d = np.subtract(t[1:], t[:-1], out=scratch(("d", name), t.size - 1))
    if d.size and d.min() < 0:
        raise ValueError(f"times_{name}_ps must be sorted (non-decreasing)")
    if s.dtype.kind not in "iu" or (s.size and ((s.dtype.kind == "i" and s.min() < 0)
                                                or s.max() >= n_settings)):
        raise ValueError(f"setting_{name} must be integers in [0, {n_settings})")
    if o.size and not (np.abs(o) == 1).all():
        raise ValueError(f"outcome_{name} must be +1 or -1")
    return t, s, o, d


def _offset(name, times, offset_ps):
    off = np.asarray(offset_ps)
    out = scratch(("t", name), times.size)
    if off.ndim == 0:
        return np.subtract(times, int(off), out=out)
    if off.shape != times.shape:
        raise ValueError(f"offset_{name}_ps must be a scalar or one offset per click "
                         f"({times.shape}), got {off.shape}")
    return np.subtract(times, off.astype(np.int64, copy=False), out=out)


def _apply_offset(name, t, s, o, d, offset_ps):
    """Subtract the light-time offset; re-sort (stably) if per-click offsets reordered."""
    per_click = np.ndim(offset_ps) > 0
    if not (per_click or offset_ps):
        return t, s, o, d
    t = _offset(name, t, offset_ps)
    if per_click:  # a scalar offset keeps the order and the differences
        d = np.subtract(t[1:], t[:-1], out=scratch(("d", name), t.size - 1))
        if d.size and d.min() < 0:  # per-click offsets may (rarely) reorder
            order = np.argsort(t, kind="stable")
            t, s, o = t[order], s[order], o[order]
            d = np.subtract(t[1:], t[:-1])
    return t, s, o, d


def _tau_ps(coincidence_window_s):
    tau = float(coincidence_window_s)
    if not np.isfinite(tau) or tau < 0:
        raise ValueError("coincidence_window_s must be a finite number >= 0")
    return int(round(tau * PS_PER_S))


def merge_multi_clicks(rng, times_ps, setting, outcome, tau_c_ps):
    """Merge clicks closer than ``tau_c_ps`` to their predecessor (:mod:`.click_pairing`).

    Returns ``(times_ps, setting, outcome)`` of the merged clicks.
    """
    t = np.asarray(times_ps)
    s, o = np.asarray(setting), np.asarray(outcome)
    if t.size < 2:
        return t, s, o
    later = later_clicks(np.diff(t), np.array([t.size]), tau_c_ps)
    if not later.size:
        return t, s, o
    tm, sm, om, cl = merged(t, s, o, later)
    om[cl] = random_outcomes(rng, cl.size)
    return tm, sm, om


def find_coincidences(rng, times_a_ps, setting_a, outcome_a, times_b_ps, setting_b, outcome_b,
                      coincidence_window_s, n_settings_a, n_settings_b, offset_a_ps=0,
                      offset_b_ps=0):
    """Coincidence table and singles from two click streams; a :class:`Coincidences`.

    ``times_*_ps`` sorted int64 detection times; ``offset_*_ps`` light-time
    offsets to subtract (scalar or per click); ``coincidence_window_s`` the coincidence
    window (coincidence if ``|dt| <= tau_c / 2``).  ``rng`` draws the random
    outcome of multi-clicks.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    tau_ps = _tau_ps(coincidence_window_s)
    na, nb = int(n_settings_a), int(n_settings_b)
    ta, sa, oa, da = _check_end("a", times_a_ps, setting_a, outcome_a, na)
    tb, sb, ob, db = _check_end("b", times_b_ps, setting_b, outcome_b, nb)
    ta, sa, oa, da = _apply_offset("a", ta, sa, oa, da, offset_a_ps)
    tb, sb, ob, db = _apply_offset("b", tb, sb, ob, db, offset_b_ps)
    a = EndSegments(ta, sa, oa, da, np.array([ta.size], dtype=np.int64))
    b = EndSegments(tb, sb, ob, db, np.array([tb.size], dtype=np.int64))
    return pair_windows([rng], a, b, tau_ps, na, nb)[0]


def window_coincidences(rng, window: Window, settings, coincidence_window_s=1e-9):
    """:func:`find_coincidences` for a :class:`clicks.Window` (offsets from its link state)."""
    return windows_coincidences([rng], [window], settings, coincidence_window_s)[0]


def _trusted(windows, settings):
    """True when every window holds clicks of :func:`clicks.simulate_windows` valid for
    ``settings`` (read-only arrays, valid by construction: no checks needed)."""
    for w in windows:
        sim_a, sim_b = simulated_n_settings(w.a), simulated_n_settings(w.b)
        if sim_a is None or sim_b is None or sim_a > settings.n_a or sim_b > settings.n_b:
            return False
    return True


_LIGHT_TIME = {"a": ("light_time_a_s", "light_time_rate_a"),
               "b": ("light_time_b_s", "light_time_rate_b")}


def _corrected_end(windows, end):
    """End ``end`` ("a" or "b") of all windows, concatenated, light time removed as
    :func:`light_time_offset_ps` gives it (a window the correction reorders re-sorted
    stably): an :class:`EndSegments`."""
    lt_name, rate_name = _LIGHT_TIME[end]
    if len(windows) == 1:  # the window's own arrays: no copies but the corrected times
        w = windows[0]
        times, setting, outcome = w.a if end == "a" else w.b
        sizes = [times.size]
        lt = getattr(w.link, lt_name)
        rate = [getattr(w.link, rate_name)]
        if rate[0]:
            times = np.subtract(times, offsets_ps(times, start_ps(w.t_start_s), lt * PS_PER_S,
                                                  rate[0]),
                                out=scratch(("batch", end), times.size))
        elif lt:
            times = np.subtract(times, int(round(lt * PS_PER_S)),
                                out=scratch(("batch", end), times.size))
    else:
        ends = [getattr(w, end) for w in windows]
        sizes = [e.times_ps.size for e in ends]
        lt = [getattr(w.link, lt_name) for w in windows]
        rate = [getattr(w.link, rate_name) for w in windows]
        times = np.concatenate([e.times_ps for e in ends],
                               out=scratch(("batch", end), sum(sizes)))
        setting = np.concatenate([e.setting for e in ends])
        outcome = np.concatenate([e.outcome for e in ends])
        bounds = [0, *accumulate(sizes)]
        for k in range(len(windows)):
            if lt[k] and sizes[k] and not rate[k]:
                times[bounds[k]:bounds[k + 1]] -= int(round(lt[k] * PS_PER_S))
        if any(rate):
            seg = np.repeat(np.arange(len(windows)), sizes)
            t0_ps = np.array([start_ps(w.t_start_s) for w in windows], dtype=np.int64)
            lt_ps = np.array([x * PS_PER_S for x in lt])
            rates = np.array(rate, dtype=float)
            if all(rate):
                times -= offsets_ps(times, t0_ps[seg], lt_ps[seg], rates[seg])
            else:
                sel = np.flatnonzero(rates[seg] != 0.0)
                ws = seg[sel]
                times[sel] -= offsets_ps(times[sel], t0_ps[ws], lt_ps[ws], rates[ws])
    diff = np.subtract(times[1:], times[:-1], out=scratch(("batch d", end), times.size - 1))
    if any(rate) and diff.size and diff.min() < 0:  # a moving light time may (rarely) reorder
        bounds = np.cumsum(sizes)
        back = np.flatnonzero(diff < 0) + 1     # clicks earlier than the one before them
        back = back[~np.isin(back, bounds)]     # a window's first click may be
        if back.size:
            if len(windows) == 1:  # the window's (read-only) arrays
                setting, outcome = setting.copy(), outcome.copy()
            for k in np.unique(np.searchsorted(bounds, back, side="right")).tolist():
                lo, hi = int(bounds[k] - sizes[k]), int(bounds[k])
                order = np.argsort(times[lo:hi], kind="stable")
                for y in (times, setting, outcome):
                    y[lo:hi] = y[lo:hi][order]
            diff = np.subtract(times[1:], times[:-1], out=diff)
    return EndSegments(times, setting, outcome, diff, np.array(sizes, dtype=np.int64))


def windows_coincidences(rngs, windows, settings, coincidence_window_s=1e-9):
    """The coincidences of several windows at once: a list of :class:`Coincidences`.

    Result ``k`` is :func:`find_coincidences` of ``windows[k]``'s clicks (offsets from its
    link state), drawing from ``rngs[k]``.  Windows of :mod:`.clicks` are searched together;
    others (copied or received: their arrays are checked) one by one.
    """
    n_w = len(windows)
    if len(rngs) != n_w:
        raise ValueError("rngs and windows must have one entry per window")
    tau_ps = _tau_ps(coincidence_window_s)
    if not n_w:
        return []
    if not _trusted(windows, settings) or any(not isinstance(g, np.random.Generator)
                                              for g in rngs):
        return [_checked_window(g, w, settings, coincidence_window_s)
                for g, w in zip(rngs, windows)]
    return pair_windows(rngs, _corrected_end(windows, "a"), _corrected_end(windows, "b"),
                        tau_ps, int(settings.n_a), int(settings.n_b))


def _checked_window(rng, window, settings, coincidence_window_s):
    """:func:`find_coincidences` of a window whose clicks are checked."""
    lk = window.link
    off_a, off_b = (
        light_time_offset_ps(end.times_ps, window.t_start_s, lt, rate) if rate
        else int(round(lt * PS_PER_S))
        for end, lt, rate in ((window.a, lk.light_time_a_s, lk.light_time_rate_a),
                              (window.b, lk.light_time_b_s, lk.light_time_rate_b)))
    return find_coincidences(rng, *window.a, *window.b, coincidence_window_s, settings.n_a,
                             settings.n_b, off_a, off_b)
