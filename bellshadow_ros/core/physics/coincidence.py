"""Coincidence finder on plain arrays of clicks (docs/physics.md §3).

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

:func:`windows_coincidences` searches several windows of :mod:`.clicks` at once, each
exactly as :func:`window_coincidences` would (each window's own generator).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..units import PS_PER_S
from .clicks import Window, light_time_offset_ps, simulated_n_settings
from .randbits import random_outcomes
from .scratch import scratch


class Coincidences(NamedTuple):
    """Output of :func:`find_coincidences`."""
    table: np.ndarray          # int64 (nA, nB, 2, 2)
    singles_a: np.ndarray      # int64 (nA, 2) after multi-click merging
    singles_b: np.ndarray      # int64 (nB, 2)
    index_a: np.ndarray        # indices (into the merged A clicks) of each coincidence
    index_b: np.ndarray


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


def _merge(rng, t, s, o, d, tau_c_ps):
    """:func:`merge_multi_clicks` given ``d = diff(t)``."""
    if t.size < 2:
        return t, s, o
    later = (d <= tau_c_ps).nonzero()[0]  # click i + 1 continues the cluster of click i
    if not later.size:
        return t, s, o
    later += 1  # indices of the clicks that are not the first of their cluster
    keep = np.ones(t.size, dtype=bool)
    keep[later] = False
    tm, sm, om = t[keep], s[keep], o[keep]
    # merged index of the cluster of each later click; one entry per multi-click cluster
    cl = later - np.arange(1, later.size + 1)
    if cl.size > 1:
        cl = cl[np.concatenate(([True], cl[1:] != cl[:-1]))]
    om[cl] = random_outcomes(rng, cl.size)
    return tm, sm, om


_NO_INDEX = np.empty(0, dtype=np.int64)
_PAD_LIMIT = 2 ** 62  # sentinels only where they and their distances stay far from overflow


def _codes(s, o, n):
    """Per click ``2 setting + (outcome < 0)`` (a fresh array): the singles' cell."""
    if s.dtype == np.uint8 and o.dtype == np.int8 and n <= 128:
        code = np.left_shift(s, np.uint8(1))
        code |= o.view(np.uint8) >> np.uint8(7)   # sign bit: 1 for -1
        return code
    code = s.astype(np.int64) * 2
    code += o < 0
    return code


def _cell_counts(code, n_cells):
    """``bincount(code, minlength=n_cells)`` (int64); a few compares for few cells (no int cast)."""
    if n_cells > 8 or code.dtype != np.uint8:
        return np.bincount(code, minlength=n_cells)
    out = np.empty(n_cells, dtype=np.int64)
    rest = code.size
    for c in range(n_cells - 1):
        k = np.count_nonzero(code == c)
        out[c] = k
        rest -= k
    out[n_cells - 1] = rest
    return out


def _padded(name, t, tb, h):
    """``t`` with a sentinel before and after (a scratch array), or None near int64 limits.

    The sentinels lie more than ``h`` from every ``tb`` and keep ``t`` sorted, so the
    neighbours of a query are ``j - 1`` and ``j`` (``j`` its left insertion point) with no
    clipping, and distances to them are >= 0 without ``abs``.
    """
    lo = min(int(t[0]), int(tb[0])) - h - 1
    hi = max(int(t[-1]), int(tb[-1])) + h + 1
    if lo < -_PAD_LIMIT or hi > _PAD_LIMIT:
        return None
    n = t.size
    tp = scratch(("p", name), n + 2)
    if tp is None:
        tp = np.empty(n + 2, dtype=np.int64)
    tp[0] = lo
    tp[n + 1] = hi
    tp[1:n + 1] = t
    return tp


def _core(rng, ta, sa, oa, da, tb, sb, ob, db, tau_ps, na, nb):
    """:func:`find_coincidences` on checked, offset-corrected clicks (``d* = diff(t*)``)."""
    # A (searched): multi-clicks merged in place (every click of a cluster carries the
    # cluster's time and cell; ``later_a`` the clicks that are not first in their cluster);
    # B (the queries) compacted.  The draws come in the same order as two calls of
    # merge_multi_clicks
    code_a = _codes(sa, oa, na)
    later_a = _NO_INDEX
    first_a = None
    if ta.size >= 2:
        later = (da <= tau_ps).nonzero()[0]
        if later.size:
            later += 1
            # later clicks of one cluster are consecutive
            new_run = np.empty(later.size, dtype=bool)
            new_run[0] = True
            np.not_equal(later[1:], later[:-1] + 1, out=new_run[1:])
            firsts = later[new_run] - 1                 # first click of each multi-click cluster
            cluster = np.cumsum(new_run) - 1
            first_a = firsts[cluster]
            new = random_outcomes(rng, firsts.size)
            cf = code_a[firsts]
            cf &= ~1 if cf.dtype != np.uint8 else np.uint8(0xFE)
            cf |= new < 0
            code_a[firsts] = cf
            code_a[later] = cf[cluster]
            later_a = later
    tb, sb, ob = _merge(rng, tb, sb, ob, db, tau_ps)
    code_b = _codes(sb, ob, nb)

    ia = ib = hit = _NO_INDEX
    if ta.size and tb.size:
        h = tau_ps // 2  # |dt| <= tau / 2 for integer dt
        tp = _padded("a", ta, tb, h)
        if tp is not None:
            if first_a is not None:
                tp[later_a + 1] = ta[first_a]
            j = tp.searchsorted(tb)                # in [1, n]: tp[j - 1] < tb <= tp[j]
            jm = j - 1
            dl = tb - tp[jm]
            dr = tp[j] - tb
            closer_right = dr < dl
            np.minimum(dl, dr, out=dl)
            ib = (dl <= h).nonzero()[0]
            hit = jm[ib]                           # padded index of the left neighbour - 1
            hit += closer_right[ib]
            hit -= 1                               # index into ta
        else:  # times within 2**62 of the int64 limits: clipped neighbours
            tf = ta.copy()
            if first_a is not None:
                tf[later_a] = ta[first_a]
            j = tf.searchsorted(tb)
            left = j - 1
            np.maximum(left, 0, out=left)
            right = np.minimum(j, ta.size - 1, out=j)
            dl = np.abs(tb - tf[left])
            dr = np.abs(tf[right] - tb)
            closer_right = dr < dl
            d = np.where(closer_right, dr, dl)
            ib = (d <= h).nonzero()[0]
            hit = np.where(closer_right[ib], right[ib], left[ib])
        ia = hit
        if later_a.size:  # indices of the merged clicks
            ia = hit - later_a.searchsorted(hit, side="right")
    # table[i, j, oa, ob] from the cells 2 i + oa, 2 j + ob
    flat = np.multiply(code_a[hit], 2 * nb, dtype=np.int64)
    flat += code_b[ib]
    table = np.bincount(flat, minlength=na * nb * 4).reshape(na, 2, nb, 2).transpose(0, 2, 1, 3)
    table = np.ascontiguousarray(table)
    singles_a = _cell_counts(code_a, 2 * na)
    if later_a.size:  # each cluster once
        singles_a -= np.bincount(code_a[later_a], minlength=2 * na)
    singles_b = _cell_counts(code_b, 2 * nb)
    return Coincidences(table, singles_a.reshape(na, 2), singles_b.reshape(nb, 2), ia, ib)


def merge_multi_clicks(rng, times_ps, setting, outcome, tau_c_ps):
    """Merge clicks closer than ``tau_c_ps`` to their predecessor (see module docstring).

    Returns ``(times_ps, setting, outcome)`` of the merged clicks.
    """
    t = np.asarray(times_ps)
    s, o = np.asarray(setting), np.asarray(outcome)
    if t.size < 2:
        return t, s, o
    return _merge(rng, t, s, o, np.diff(t), tau_c_ps)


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
    tau = float(coincidence_window_s)
    if not np.isfinite(tau) or tau < 0:
        raise ValueError("coincidence_window_s must be a finite number >= 0")
    tau_ps = int(round(tau * PS_PER_S))
    na, nb = int(n_settings_a), int(n_settings_b)
    ta, sa, oa, da = _check_end("a", times_a_ps, setting_a, outcome_a, na)
    tb, sb, ob, db = _check_end("b", times_b_ps, setting_b, outcome_b, nb)
    ta, sa, oa, da = _apply_offset("a", ta, sa, oa, da, offset_a_ps)
    tb, sb, ob, db = _apply_offset("b", tb, sb, ob, db, offset_b_ps)
    return _core(rng, ta, sa, oa, da, tb, sb, ob, db, tau_ps, na, nb)


def window_coincidences(rng, window: Window, settings, coincidence_window_s=1e-9):
    """:func:`find_coincidences` for a :class:`clicks.Window` (offsets from its link state)."""
    lk = window.link
    n_a, n_b = settings.n_a, settings.n_b
    a, b = window.a, window.b
    sim_a, sim_b = simulated_n_settings(a), simulated_n_settings(b)
    if (sim_a is not None and sim_b is not None and sim_a <= n_a and sim_b <= n_b
            and isinstance(rng, np.random.Generator)):
        # clicks of simulate_window (read-only arrays, valid by construction): no checks
        tau = float(coincidence_window_s)
        if not np.isfinite(tau) or tau < 0:
            raise ValueError("coincidence_window_s must be a finite number >= 0")
        ends = []
        for name, end, lt, rate in (("a", a, lk.light_time_a_s, lk.light_time_rate_a),
                                    ("b", b, lk.light_time_b_s, lk.light_time_rate_b)):
            t = end.times_ps
            d = np.subtract(t[1:], t[:-1], out=scratch(("d", name), t.size - 1))
            off = (light_time_offset_ps(t, window.t_start_s, lt, rate) if rate
                   else int(round(lt * PS_PER_S)))
            ends.append(_apply_offset(name, t, end.setting, end.outcome, d, off))
        return _core(rng, *ends[0], *ends[1], int(round(tau * PS_PER_S)), int(n_a), int(n_b))
    off_a, off_b = (
        light_time_offset_ps(end.times_ps, window.t_start_s, lt, rate) if rate
        else int(round(lt * PS_PER_S))
        for end, lt, rate in ((window.a, lk.light_time_a_s, lk.light_time_rate_a),
                              (window.b, lk.light_time_b_s, lk.light_time_rate_b)))
    return find_coincidences(rng, *window.a, *window.b, coincidence_window_s, settings.n_a,
                             settings.n_b, off_a, off_b)



class _SegmentOf:
    """``_SegmentOf(ends)[idx]``: the segment (window) of each element index ``idx`` of
    consecutive segments ending at ``ends``."""

    def __init__(self, ends):
        self.ends = ends

    def __getitem__(self, idx):
        return np.searchsorted(self.ends, idx, side="right")


def _segment_counts(code, n_cells, starts, lengths):
    """Counts of each code value ``< n_cells`` in each segment: int64 (segments, n_cells)."""
    out = np.zeros((lengths.size, n_cells), dtype=np.int64)
    for k in np.flatnonzero(lengths):
        out[k] = _cell_counts(code[starts[k]:starts[k] + lengths[k]], n_cells)
    return out


def _window_ends_fast(windows, settings):
    """True when every window holds clicks of :func:`clicks.simulate_window` valid for
    ``settings`` (the fast path of :func:`window_coincidences`)."""
    for w in windows:
        sim_a, sim_b = simulated_n_settings(w.a), simulated_n_settings(w.b)
        if sim_a is None or sim_b is None or sim_a > settings.n_a or sim_b > settings.n_b:
            return False
    return True


def _corrected_end(windows, end, sizes):
    """Light-time corrected times (int64) of end ``end`` ("a" or "b") of all windows,
    concatenated, each as :func:`window_coincidences` corrects it; None if a window's
    per-click correction reorders its clicks.  ``sizes``: the windows' click counts."""
    times = np.concatenate([getattr(w, end).times_ps for w in windows],
                           out=scratch(("batch", end), int(np.sum(sizes))))
    lt = [getattr(w.link, f"light_time_{end}_s") for w in windows]
    rate = [getattr(w.link, f"light_time_rate_{end}") for w in windows]
    flat = [int(round(x * PS_PER_S)) for x in lt]
    ends = np.cumsum(sizes)
    if not any(rate):
        for k, off in enumerate(flat):
            if off and sizes[k]:
                times[ends[k] - sizes[k]:ends[k]] -= off
        return times
    # light_time_offset_ps of every click, with its window's numbers
    seg = np.repeat(np.arange(len(windows)), sizes)
    per_click = np.array([bool(r) for r in rate])[seg]
    t0_ps = np.array([int(round(w.t_start_s * PS_PER_S)) for w in windows], dtype=np.int64)
    lt_ps = np.array([x * PS_PER_S for x in lt])
    rt = np.array(rate, dtype=float)
    off = (times - t0_ps[seg]).astype(float)
    off -= lt_ps[seg]
    off *= rt[seg]
    off /= 1.0 + rt[seg]
    off += lt_ps[seg]
    np.rint(off, out=off)
    off = off.astype(np.int64)
    times -= np.where(per_click, off, np.array(flat, dtype=np.int64)[seg])
    if times.size > 1:
        d = times[1:] < times[:-1]
        d &= seg[1:] == seg[:-1]
        if d.any():
            return None
    return times


def windows_coincidences(rngs, windows, settings, coincidence_window_s=1e-9):
    """:func:`window_coincidences` for several windows at once: a list of :class:`Coincidences`.

    Result ``k`` is exactly ``window_coincidences(rngs[k], windows[k], settings,
    coincidence_window_s)`` (the same draws from each window's generator).  The windows are
    searched together, shifted apart on one time axis by more than the coincidence window;
    windows not made by :mod:`.clicks` (or whose light-time correction reorders clicks) are
    searched one by one.
    """
    n_w = len(windows)
    if len(rngs) != n_w:
        raise ValueError("rngs and windows must have one entry per window")
    tau = float(coincidence_window_s)
    if not np.isfinite(tau) or tau < 0:
        raise ValueError("coincidence_window_s must be a finite number >= 0")
    tau_ps = int(round(tau * PS_PER_S))
    na, nb = int(settings.n_a), int(settings.n_b)

    def one_by_one():
        return [window_coincidences(g, w, settings, tau) for g, w in zip(rngs, windows)]

    if not n_w or not _window_ends_fast(windows, settings) \
            or any(not isinstance(g, np.random.Generator) for g in rngs):
        return one_by_one()
    len_a = np.array([w.a.times_ps.size for w in windows], dtype=np.int64)
    len_b = np.array([w.b.times_ps.size for w in windows], dtype=np.int64)
    end_a = np.cumsum(len_a)
    start_a0 = end_a - len_a
    wa = _SegmentOf(end_a)  # the window of an A click index (indexing with an index array)
    wb = np.repeat(np.arange(n_w), len_b)
    ta = _corrected_end(windows, "a", len_a)
    tb = _corrected_end(windows, "b", len_b)
    if ta is None or tb is None:
        return one_by_one()
    # shift the windows apart: window k + 1 starts 2 tau + 2 ps after window k ends
    lo = np.full(n_w, np.iinfo(np.int64).max)
    hi = np.full(n_w, np.iinfo(np.int64).min)
    for t, lens in ((ta, len_a), (tb, len_b)):
        ends = np.cumsum(lens)
        has = lens > 0
        first = np.where(has, t[np.minimum(ends - lens, t.size - 1)] if t.size else 0, lo)
        last = np.where(has, t[np.maximum(ends - 1, 0)] if t.size else 0, hi)
        np.minimum(lo, first, out=lo)
        np.maximum(hi, last, out=hi)
    empty = lo > hi
    lo[empty], hi[empty] = 0, 0
    if lo.min() < -_PAD_LIMIT // 4 or hi.max() > _PAD_LIMIT // 4:
        return one_by_one()
    span = hi - lo + 2 * tau_ps + 2
    shift = np.cumsum(span) - span - lo
    if int(shift.max()) + int(hi.max()) > _PAD_LIMIT // 2 or \
            int(shift.min()) + int(lo.min()) < -_PAD_LIMIT // 2:
        return one_by_one()
    for k in np.flatnonzero(shift[:n_w] != 0):
        ta[start_a0[k]:end_a[k]] += shift[k]
    tb += shift[wb]
    sa = np.concatenate([w.a.setting for w in windows])
    oa = np.concatenate([w.a.outcome for w in windows])
    sb = np.concatenate([w.b.setting for w in windows])
    ob = np.concatenate([w.b.outcome for w in windows])
    da = np.subtract(ta[1:], ta[:-1], out=scratch(("batch d", "a"), ta.size - 1))
    db = np.subtract(tb[1:], tb[:-1], out=scratch(("batch d", "b"), tb.size - 1))

    # multi-click clusters of both ends, and their outcome draws window by window (A, then B)
    code_a = _codes(sa, oa, na)
    later_a = (da <= tau_ps).nonzero()[0] + 1 if ta.size >= 2 else _NO_INDEX
    later_b = (db <= tau_ps).nonzero()[0] + 1 if tb.size >= 2 else _NO_INDEX
    if later_a.size:
        new_run = np.empty(later_a.size, dtype=bool)
        new_run[0] = True
        np.not_equal(later_a[1:], later_a[:-1] + 1, out=new_run[1:])
        firsts = later_a[new_run] - 1
        cluster = np.cumsum(new_run) - 1
        first_a = firsts[cluster]
        n_cl_a = np.bincount(wa[firsts], minlength=n_w)
    else:
        n_cl_a = np.zeros(n_w, dtype=np.int64)
    if later_b.size:
        cl = later_b - np.arange(1, later_b.size + 1)
        if cl.size > 1:
            cl = cl[np.concatenate(([True], cl[1:] != cl[:-1]))]
        n_cl_b = np.bincount(wb[later_b[np.concatenate(
            ([True], later_b[1:] != later_b[:-1] + 1))]], minlength=n_w)
    else:
        n_cl_b = np.zeros(n_w, dtype=np.int64)
    new_a, new_b = [], []
    for k, g in enumerate(rngs):
        if n_cl_a[k]:
            new_a.append(random_outcomes(g, int(n_cl_a[k])))
        if n_cl_b[k]:
            new_b.append(random_outcomes(g, int(n_cl_b[k])))
    if later_a.size:
        new = np.concatenate(new_a)
        cf = code_a[firsts]
        cf &= ~1 if cf.dtype != np.uint8 else np.uint8(0xFE)
        cf |= new < 0
        code_a[firsts] = cf
        code_a[later_a] = cf[cluster]
    merged_b = np.ones(tb.size, dtype=bool)
    if later_b.size:
        merged_b[later_b] = False
        tb, sb, ob, wb = tb[merged_b], sb[merged_b], ob[merged_b], wb[merged_b]
        ob[cl] = np.concatenate(new_b)
    code_b = _codes(sb, ob, nb)

    # one-to-one pairing on the shared axis (as _core)
    ia = ib = hit = _NO_INDEX
    if ta.size and tb.size:
        h = tau_ps // 2
        tp = scratch(("batch p", "a"), ta.size + 2)
        if tp is None:
            tp = np.empty(ta.size + 2, dtype=np.int64)
        tp[0] = min(int(ta[0]), int(tb[0])) - h - 1
        tp[-1] = max(int(ta[-1]), int(tb[-1])) + h + 1
        tp[1:-1] = ta
        if later_a.size:
            tp[later_a + 1] = ta[first_a]
        # each window's B clicks searched in its own A clicks (and their two neighbours)
        j = np.empty(tb.size, dtype=np.int64)
        b0 = 0
        for b1, a0, a1 in zip(np.cumsum(np.bincount(wb, minlength=n_w)).tolist(),
                              start_a0.tolist(), (end_a + 2).tolist()):
            if b1 > b0:
                np.add(tp[a0:a1].searchsorted(tb[b0:b1]), a0, out=j[b0:b1])
            b0 = b1
        jm = j - 1
        dl = tb - tp[jm]
        dr = tp[j] - tb
        closer_right = dr < dl
        np.minimum(dl, dr, out=dl)
        ib = (dl <= h).nonzero()[0]
        hit = jm[ib]
        hit += closer_right[ib]
        hit -= 1
        ia = hit - later_a.searchsorted(hit, side="right") if later_a.size else hit
    w_hit = wb[ib]
    flat = np.multiply(code_a[hit], 2 * nb, dtype=np.int64)
    flat += code_b[ib]
    flat += w_hit * (na * nb * 4)
    tables = np.bincount(flat, minlength=n_w * na * nb * 4).reshape(n_w, na, 2, nb, 2)
    tables = np.ascontiguousarray(tables.transpose(0, 1, 3, 2, 4))
    singles_a = _segment_counts(code_a, 2 * na, start_a0, len_a).reshape(-1)
    if later_a.size:
        singles_a -= np.bincount(wa[later_a] * (2 * na) + code_a[later_a],
                                 minlength=n_w * 2 * na)
    singles_b = np.bincount(wb * (2 * nb) + code_b, minlength=n_w * 2 * nb)
    singles_a = singles_a.reshape(n_w, na, 2)
    singles_b = singles_b.reshape(n_w, nb, 2)
    # indices into each window's merged clicks
    merged_len_a = len_a - (np.bincount(wa[later_a], minlength=n_w) if later_a.size else 0)
    start_a = np.cumsum(merged_len_a) - merged_len_a
    merged_len_b = np.bincount(wb, minlength=n_w)
    start_b = np.cumsum(merged_len_b) - merged_len_b
    cut = np.searchsorted(w_hit, np.arange(n_w + 1))
    ia = ia - start_a[w_hit]
    ib = ib - start_b[w_hit]
    return [Coincidences(tables[k], singles_a[k], singles_b[k], ia[cut[k]:cut[k + 1]],
                         ib[cut[k]:cut[k + 1]]) for k in range(n_w)]
