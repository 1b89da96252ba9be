"""The coincidence law on the clicks of many windows at once (:mod:`.coincidence`).

Each window's clicks are searched on their own, and their random draws come from the
window's own generator: the outcomes of A's multi-click clusters, then B's.

1. Multi-clicks: clicks of one end closer than ``tau_c`` to the previous one form a
   cluster that counts once, at its first click's time and setting, with a uniformly
   random outcome when the cluster has more than one click.
2. Pair A and B one-to-one: a B click and the nearest A click form a coincidence when
   their times differ by at most ``tau_c / 2`` (ties: the earlier A click).  After step 1
   clicks of an end are more than ``tau_c`` apart, so a window of width ``tau_c`` holds at
   most one click of each end and nearest-neighbour pairing is one-to-one.
3. Count: table ``(nA, nB, 2, 2)`` indexed ``[i, j, oa, ob]`` with outcome index 0 for +1
   and 1 for -1; singles per end ``(n_settings, 2)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .randbits import random_outcomes
from .scratch import scratch


class Coincidences(NamedTuple):
    """Output of :func:`.coincidence.find_coincidences`."""
    table: np.ndarray          # int64 (nA, nB, 2, 2)
    singles_a: np.ndarray      # int64 (nA, 2) after multi-click merging
    singles_b: np.ndarray      # int64 (nB, 2)
    index_a: np.ndarray        # indices (into the merged A clicks) of each coincidence
    index_b: np.ndarray


class EndSegments(NamedTuple):
    """The clicks of one end of several windows, concatenated: each window's ``times_ps``
    (int64, light time removed, sorted), ``setting``, ``outcome`` (+1/-1), ``diff_ps``
    (``diff(times_ps)``, across windows too) and ``lengths`` (clicks per window, int64)."""
    times_ps: np.ndarray
    setting: np.ndarray
    outcome: np.ndarray
    diff_ps: np.ndarray
    lengths: np.ndarray


_NO_INDEX = np.empty(0, dtype=np.int64)


def codes(s, o, n):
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


def _segment_counts(code, n_cells, lengths):
    """Counts of each code value ``< n_cells`` in each of consecutive segments of ``lengths``:
    int64 (segments, n_cells)."""
    out = np.zeros((lengths.size, n_cells), dtype=np.int64)
    i0 = 0
    for k, n in enumerate(lengths.tolist()):
        if n:
            out[k] = _cell_counts(code[i0:i0 + n], n_cells)
            i0 += n
    return out


def later_clicks(diff_ps, ends, tau_ps):
    """Indices of the clicks that continue the cluster of the click before them (closer
    than ``tau_ps``, in the same window; ``ends``: the windows' cumulative lengths)."""
    if not diff_ps.size:
        return _NO_INDEX
    close = diff_ps <= tau_ps
    if ends.size > 1:
        bounds = ends[:-1]
        bounds = bounds[(bounds > 0) & (bounds <= diff_ps.size)]
        close[bounds - 1] = False   # a window's first click starts a cluster
    later = close.nonzero()[0]
    later += 1
    return later


def merged(t, s, o, later):
    """The clicks ``t, s, o`` with the ``later`` ones (:func:`later_clicks`) dropped, and
    the merged index of each multi-click cluster (whose outcome the caller draws anew)."""
    keep = np.ones(t.size, dtype=bool)
    keep[later] = False
    cl = later - np.arange(1, later.size + 1)
    if cl.size > 1:
        cl = cl[np.concatenate(([True], cl[1:] != cl[:-1]))]
    return t[keep], s[keep], o[keep], cl


def _window_of(ends, idx):
    """The window of each element index ``idx`` of windows ending at ``ends``."""
    return np.searchsorted(ends, idx, side="right")


def _per_window(ends, idx, n_w):
    """How many of the element indices ``idx`` fall in each window (``ends``: cumulative
    lengths): a list of ``n_w`` ints."""
    if n_w == 1:
        return [idx.size]
    return np.bincount(_window_of(ends, idx), minlength=n_w).tolist()


def pair_windows(rngs, a: EndSegments, b: EndSegments, tau_ps, na, nb):
    """The coincidences of each window ``k`` of ``a`` and ``b`` (``na`` / ``nb`` settings),
    drawing from ``rngs[k]``: a list of :class:`Coincidences`."""
    n_w = len(rngs)
    len_a, len_b = a.lengths, b.lengths
    end_a, end_b = (len_a, len_b) if n_w == 1 else (np.cumsum(len_a), np.cumsum(len_b))
    ta = a.times_ps
    # A (searched): multi-clicks merged in place (every click of a cluster carries the
    # cluster's time and cell; ``later_a`` the clicks that are not first in their cluster);
    # B (the queries) compacted
    code_a = codes(a.setting, a.outcome, na)
    later_a = later_clicks(a.diff_ps, end_a, tau_ps)
    later_b = later_clicks(b.diff_ps, end_b, tau_ps)
    n_cl_a = n_cl_b = [0] * n_w
    if later_a.size:  # later clicks of one cluster are consecutive
        new_run = np.empty(later_a.size, dtype=bool)
        new_run[0] = True
        np.not_equal(later_a[1:], later_a[:-1] + 1, out=new_run[1:])
        firsts = later_a[new_run] - 1                 # first click of each multi-click cluster
        cluster = np.cumsum(new_run) - 1
        first_a = firsts[cluster]
        n_cl_a = _per_window(end_a, firsts, n_w)
    if later_b.size:
        runs = np.concatenate(([True], later_b[1:] != later_b[:-1] + 1))
        n_cl_b = _per_window(end_b, later_b[runs], n_w)
    new_a, new_b = [], []
    for k in range(n_w) if n_w > 1 or n_cl_a[0] or n_cl_b[0] else ():
        if n_cl_a[k]:
            new_a.append(random_outcomes(rngs[k], n_cl_a[k]))
        if n_cl_b[k]:
            new_b.append(random_outcomes(rngs[k], n_cl_b[k]))
    if later_a.size:
        cf = code_a[firsts]
        cf &= ~1 if cf.dtype != np.uint8 else np.uint8(0xFE)
        cf |= (np.concatenate(new_a) if len(new_a) > 1 else new_a[0]) < 0
        code_a[firsts] = cf
        code_a[later_a] = cf[cluster]
    tb, sb, ob = b.times_ps, b.setting, b.outcome
    mlen_b = len_b
    if later_b.size:
        tb, sb, ob, cl = merged(tb, sb, ob, later_b)
        ob[cl] = np.concatenate(new_b) if len(new_b) > 1 else new_b[0]
        mlen_b = len_b - np.array(_per_window(end_b, later_b, n_w))
    code_b = codes(sb, ob, nb)
    wb = np.repeat(np.arange(n_w), mlen_b) if n_w > 1 else None

    # one-to-one pairing, each window's B clicks in its own A clicks
    ia = ib = hit = _NO_INDEX
    if ta.size and tb.size:
        h = tau_ps // 2  # |dt| <= tau / 2 for integer dt
        tf = ta
        if later_a.size:
            tf = scratch(("pair", "a"), ta.size)
            if tf is None:
                tf = ta.copy()
            else:
                tf[:] = ta
            tf[later_a] = ta[first_a]
        if n_w == 1:
            j = tf.searchsorted(tb)
            q, tq, jq, n_a = None, tb, j, ta.size
        else:
            start_a0 = end_a - len_a
            has_a = len_a > 0
            j = np.empty(tb.size, dtype=np.int64)
            b1 = 0
            for k, (n_b, a0, a1) in enumerate(zip(mlen_b.tolist(), start_a0.tolist(),
                                                  end_a.tolist())):
                b0, b1 = b1, b1 + n_b
                if n_b and a1 > a0:
                    j[b0:b1] = tf[a0:a1].searchsorted(tb[b0:b1])
            q = np.flatnonzero(has_a[wb]) if mlen_b[~has_a].any() else None
            tq, jq, wq = (tb, j, wb) if q is None else (tb[q], j[q], wb[q])
            base, n_a = start_a0[wq], len_a[wq]
        left = jq - 1
        np.maximum(left, 0, out=left)
        right = np.minimum(jq, n_a - 1)
        if n_w > 1:
            left += base
            right += base
        # distances >= 0 to the neighbours inside the window; a clipped one is "negative",
        # i.e. beyond 2**63 as uint64 (differences wrap), and never the nearer
        dl = np.subtract(tq, tf[left]).view(np.uint64)
        dr = np.subtract(tf[right], tq).view(np.uint64)
        closer_right = dr < dl
        np.minimum(dl, dr, out=dl)
        sel = (dl <= h).nonzero()[0]
        hit = np.where(closer_right[sel], right[sel], left[sel])
        ib = sel if q is None else q[sel]
        ia = hit - later_a.searchsorted(hit, side="right") if later_a.size else hit
    # table[i, j, oa, ob] from the cells 2 i + oa, 2 j + ob
    flat = np.multiply(code_a[hit], 2 * nb, dtype=np.int64)
    flat += code_b[ib]
    if n_w > 1:
        w_hit = wb[ib]
        flat += w_hit * (na * nb * 4)
    tables = np.bincount(flat, minlength=n_w * na * nb * 4).reshape(
        (na, 2, nb, 2) if n_w == 1 else (n_w, na, 2, nb, 2))
    tables = np.ascontiguousarray(tables.swapaxes(-3, -2))
    singles_a = (_cell_counts(code_a, 2 * na) if n_w == 1
                 else _segment_counts(code_a, 2 * na, len_a).reshape(-1))
    if later_a.size:  # each cluster once
        later_cells = code_a[later_a]
        if n_w > 1:
            wa_later = _window_of(end_a, later_a)
            later_cells = wa_later * (2 * na) + later_cells
        singles_a -= np.bincount(later_cells, minlength=n_w * 2 * na)
    if n_w == 1:
        return [Coincidences(tables, singles_a.reshape(na, 2),
                             _cell_counts(code_b, 2 * nb).reshape(nb, 2), ia, ib)]
    singles_a = singles_a.reshape(n_w, na, 2)
    singles_b = _segment_counts(code_b, 2 * nb, mlen_b).reshape(n_w, nb, 2)
    # indices into each window's merged clicks
    merged_len_a = len_a - (np.bincount(wa_later, minlength=n_w) if later_a.size else 0)
    start_a = np.cumsum(merged_len_a) - merged_len_a
    start_b = np.cumsum(mlen_b) - mlen_b
    cut = np.searchsorted(w_hit, np.arange(n_w + 1))
    ia = ia - start_a[w_hit]
    ib = ib - start_b[w_hit]
    return [Coincidences(tables[k], singles_a[k], singles_b[k], ia[cut[k]:cut[k + 1]],
                         ib[cut[k]:cut[k + 1]]) for k in range(n_w)]
