"""Coincidence finder on plain arrays of clicks (physics contract §3).

Works on what a time tagger emits, so real hardware data can be fed in:
per end sorted int64 time tags (ps), setting indices, outcomes +1/-1.

1. Remove the light-time offsets (scalar or one per click).
2. Multi-clicks: clicks of one end closer than ``tau_c`` to the previous
   one form a cluster that counts once, at its first click's time and
   setting, with a uniformly random outcome (drawn from ``rng``) when the
   cluster has more than one click.
3. Pair A and B one-to-one: a B click and the nearest A click form a
   coincidence when their times differ by at most ``tau_c / 2``.  After
   step 2 clicks of an end are more than ``tau_c`` apart, so a window of
   width ``tau_c`` holds at most one click of each end and nearest-neighbour
   pairing is one-to-one.
4. Count: table ``(nA, nB, 2, 2)`` indexed ``[i, j, oa, ob]`` with outcome
   index 0 for +1 and 1 for -1; singles per end ``(n_settings, 2)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .clicks import PS_PER_S, Window, light_time_offset_ps


class Coincidences(NamedTuple):
    """Output of :func:`find_coincidences`."""
    table: np.ndarray          # int64 (nA, nB, 2, 2)
    singles_a: np.ndarray      # int64 (nA, 2) after multi-click merging
    singles_b: np.ndarray      # int64 (nB, 2)
    index_a: np.ndarray        # indices (into the merged A clicks) of each coincidence
    index_b: np.ndarray


def _check_end(name, times_ps, setting, outcome, n_settings):
    t = np.asarray(times_ps)
    s = np.asarray(setting)
    o = np.asarray(outcome)
    if t.ndim != 1 or s.shape != t.shape or o.shape != t.shape:
        raise ValueError(f"times_{name}_ps, setting_{name}, outcome_{name} must be 1-d arrays of equal "
                         f"length, got {t.shape}, {s.shape}, {o.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        if np.isnan(t).any():
            raise ValueError(f"times_{name}_ps contains NaN")
        raise ValueError(f"times_{name}_ps must be integer picoseconds")
    if t.size > 1 and (t[1:] < t[:-1]).any():
        raise ValueError(f"times_{name}_ps must be sorted (non-decreasing)")
    if not np.issubdtype(s.dtype, np.integer) or (s.size and (s.min() < 0 or s.max() >= n_settings)):
        raise ValueError(f"setting_{name} must be integers in [0, {n_settings})")
    if o.size and not ((o == 1) | (o == -1)).all():
        raise ValueError(f"outcome_{name} must be +1 or -1")
    return t.astype(np.int64, copy=False), s, o


def _offset(name, times, offset_ps):
    off = np.asarray(offset_ps)
    if off.ndim == 0:
        return times - int(off)
    if off.shape != times.shape:
        raise ValueError(f"offset_{name}_ps must be a scalar or one offset per click "
                         f"({times.shape}), got {off.shape}")
    return times - off.astype(np.int64)


def merge_multi_clicks(rng, times_ps, setting, outcome, tau_c_ps):
    """Merge clicks closer than ``tau_c_ps`` to their predecessor (see module docstring).

    Returns ``(times_ps, setting, outcome)`` of the merged clicks.
    """
    t = np.asarray(times_ps)
    if t.size < 2:
        return t, np.asarray(setting), np.asarray(outcome)
    start = np.empty(t.size, dtype=bool)
    start[0] = True
    np.greater(np.diff(t), tau_c_ps, out=start[1:])
    if start.all():
        return t, np.asarray(setting), np.asarray(outcome)
    first = np.flatnonzero(start)
    size = np.diff(np.append(first, t.size))
    o = np.asarray(outcome)[first].copy()
    multi = size > 1
    o[multi] = 1 - 2 * rng.integers(0, 2, size=int(multi.sum()), dtype=np.int8)
    return t[first], np.asarray(setting)[first], o


def find_coincidences(rng, times_a_ps, setting_a, outcome_a, times_b_ps, setting_b, outcome_b,
                      tau_c_s, n_settings_a, n_settings_b, offset_a_ps=0, offset_b_ps=0):
    """Coincidence table and singles from two click streams; a :class:`Coincidences`.

    ``times_*_ps`` sorted int64 detection times; ``offset_*_ps`` light-time
    offsets to subtract (scalar or per click); ``tau_c_s`` the coincidence
    window (coincidence if ``|dt| <= tau_c / 2``).  ``rng`` draws the random
    outcome of multi-clicks.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    tau = float(tau_c_s)
    if not np.isfinite(tau) or tau < 0:
        raise ValueError("tau_c_s must be a finite number >= 0")
    tau_ps = int(round(tau * PS_PER_S))
    ta, sa, oa = _check_end("a", times_a_ps, setting_a, outcome_a, n_settings_a)
    tb, sb, ob = _check_end("b", times_b_ps, setting_b, outcome_b, n_settings_b)
    # a scalar offset keeps the order; per-click offsets may (rarely) reorder
    if np.ndim(offset_a_ps) or offset_a_ps:
        ta = _offset("a", ta, offset_a_ps)
        if np.ndim(offset_a_ps) and ta.size > 1 and (ta[1:] < ta[:-1]).any():
            order = np.argsort(ta, kind="stable")
            ta, sa, oa = ta[order], sa[order], oa[order]
    if np.ndim(offset_b_ps) or offset_b_ps:
        tb = _offset("b", tb, offset_b_ps)
        if np.ndim(offset_b_ps) and tb.size > 1 and (tb[1:] < tb[:-1]).any():
            order = np.argsort(tb, kind="stable")
            tb, sb, ob = tb[order], sb[order], ob[order]
    ta, sa, oa = merge_multi_clicks(rng, ta, sa, oa, tau_ps)
    tb, sb, ob = merge_multi_clicks(rng, tb, sb, ob, tau_ps)

    ia = np.empty(0, dtype=np.int64)
    ib = np.empty(0, dtype=np.int64)
    if ta.size and tb.size:
        j = np.searchsorted(ta, tb)
        left = np.clip(j - 1, 0, ta.size - 1)
        right = np.clip(j, 0, ta.size - 1)
        dl = np.abs(tb - ta[left])
        dr = np.abs(ta[right] - tb)
        nearest = np.where(dr < dl, right, left)
        d = np.minimum(dl, dr)
        hit = 2 * d <= tau_ps
        ib = np.flatnonzero(hit)
        ia = nearest[hit]

    na, nb = int(n_settings_a), int(n_settings_b)
    oia = (oa[ia] < 0).astype(np.int64)
    oib = (ob[ib] < 0).astype(np.int64)
    flat = ((sa[ia].astype(np.int64) * nb + sb[ib]) * 2 + oia) * 2 + oib
    table = np.bincount(flat, minlength=na * nb * 4).reshape(na, nb, 2, 2)
    singles_a = np.bincount(sa.astype(np.int64) * 2 + (oa < 0), minlength=na * 2).reshape(na, 2)
    singles_b = np.bincount(sb.astype(np.int64) * 2 + (ob < 0), minlength=nb * 2).reshape(nb, 2)
    return Coincidences(table, singles_a, singles_b, ia, ib)


def window_coincidences(rng, window: Window, settings, tau_c_s=1e-9):
    """:func:`find_coincidences` for a :class:`clicks.Window` (offsets from its link state)."""
    lk = window.link
    off_a, off_b = (
        light_time_offset_ps(end.times_ps, window.t_start_s, lt, rate) if rate
        else int(round(lt * PS_PER_S))
        for end, lt, rate in ((window.a, lk.light_time_a_s, lk.light_time_rate_a),
                              (window.b, lk.light_time_b_s, lk.light_time_rate_b)))
    return find_coincidences(rng, *window.a, *window.b, tau_c_s, settings.n_a, settings.n_b,
                             off_a, off_b)
