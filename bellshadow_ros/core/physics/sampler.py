"""The exact Poisson sampler behind the count level (docs/physics.md §7).

Cells of equal mean (:func:`equal_mean_groups`) share one Poisson total per block of runs
(per run where a block's total would exceed :data:`_BLOCK_TOTAL_MAX`), split into the cells
by fair coin flips (popcounts of random words, bit-sliced for totals <= 128): Poisson
splitting makes every part an independent Poisson of its share of the mean, so every cell of
every run is Poisson with its mean, independently of the others, at a fraction of the cost
of one draw per cell.  :func:`sample_cells` is the entry point.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .bell import correlation
from .randbits import random_words

_POPCOUNT_MAX_N = 512
"""Largest ``n`` split by popcount of random words (8 words); larger ``n`` use ``rng.binomial``."""


_LOW_BITS = np.concatenate((np.left_shift(np.uint64(1), np.arange(64, dtype=np.uint64))
                             - np.uint64(1), [np.uint64(~np.uint64(0))]))
_LOW_BITS.setflags(write=False)
"""``_LOW_BITS[b]``: a uint64 with its ``b`` low bits set (0 <= b <= 64)."""


def _binomial_half(rng, n):
    """Binomial(n, 1/2) for a uint64 array ``n``: the popcount of ``n`` random bits, exactly.

    Words every element fills completely are summed unmasked; the rest are masked to each
    element's remaining bits (:data:`_LOW_BITS`).  ``n`` above :data:`_POPCOUNT_MAX_N` (rare by
    construction) is drawn by ``rng.binomial``.  Returns uint64 of ``n``'s shape.
    """
    flat = n.reshape(-1).view(np.int64)
    if not flat.size:
        return np.zeros(n.shape, dtype=np.uint64)
    n_max = int(flat.max())
    if n_max <= 64:
        bits = random_words(rng, flat.size)
        bits &= _LOW_BITS[flat]
        return np.bitwise_count(bits).astype(np.uint64).reshape(n.shape)
    huge = None
    if n_max > _POPCOUNT_MAX_N:
        huge = np.flatnonzero(flat > _POPCOUNT_MAX_N)
        big_n = flat[huge]
        flat = flat.copy()
        flat[huge] = 0
        n_max = int(flat.max())
        n_min = 0
    else:
        n_min = int(flat.min())
    full = n_min >> 6  # words every element fills: no mask
    n_words = -(-n_max // 64) - full
    cnt = np.zeros(flat.size, dtype=np.int64)
    if full:
        np.sum(np.bitwise_count(random_words(rng, (full, flat.size))), axis=0, out=cnt)
    if n_words:
        bits = random_words(rng, (n_words, flat.size))
        bits &= np.take(_masks(n_words), flat - 64 * full if full else flat, axis=1)
        cnt += np.bitwise_count(bits).sum(axis=0, dtype=np.int64)
    if huge is not None:
        cnt[huge] = rng.binomial(big_n, 0.5)
    return cnt.view(np.uint64).reshape(n.shape)


@lru_cache(maxsize=None)
def _masks(n_words):
    """uint64 (n_words, 64 n_words + 1): column ``n`` is the mask of ``n`` items, the ``n``
    low bits of ``n_words`` words (read-only)."""
    left = np.arange(64 * n_words + 1)[None, :] - 64 * np.arange(n_words)[:, None]
    m = _LOW_BITS[np.clip(left, 0, 64)]
    m.setflags(write=False)
    return m


def _bitslice_split(rng, n, depth):
    """Split ``n`` (P,) uint64 items, all ``<= 64 * _SLICE_WORDS``, into ``2**depth`` parts
    uniformly: int64 (2**depth, P).

    Item ``i`` of a point is bit ``i`` of a mask of ``ceil(max(n) / 64)`` words; level ``l``
    draws one random word per mask word and point, and sends every item of every part left
    or right by its bit of that word (the parts' items are disjoint bits, so every item's
    bits are independent fair coins)."""
    flat = n.view(np.int64)
    n_words = max(1, -(-int(flat.max(initial=0)) // 64))
    if n_words > 1:
        # a few points need the last word: split the rest with one word less, then those
        wide = np.flatnonzero(flat > 64 * (n_words - 1))
        if wide.size * 8 < flat.size:
            out = _bitslice_words(rng, np.minimum(flat, 64 * (n_words - 1)), depth, n_words - 1)
            out[:, wide] = _bitslice_split(rng, n[wide], depth)
            return out
    return _bitslice_words(rng, flat, depth, n_words)


def _bitslice_words(rng, flat, depth, n_words):
    """:func:`_bitslice_split` of int64 counts ``flat`` (all ``<= 64 n_words``) with masks of
    ``n_words`` words."""
    p_n = flat.size
    buf = np.empty(((2 << depth) - 1, n_words, p_n), dtype=np.uint64)
    cur = buf[:1]
    np.take(_masks(n_words), flat, axis=1, out=cur[0])
    free = buf[1:]
    words = random_words(rng, (depth, n_words, p_n))
    for level in range(depth):
        k = 1 << level
        nxt, free = free[: 2 * k], free[2 * k:]
        np.bitwise_and(cur, words[level], out=nxt[:k])
        np.bitwise_xor(cur, nxt[:k], out=nxt[k:])
        cur = nxt
    out = np.empty((1 << depth, p_n), dtype=np.int64)
    np.bitwise_count(cur[:, 0], out=out)
    for w in range(1, n_words):
        out += np.bitwise_count(cur[:, w])
    return out


_SLICE_WORDS = 2
"""Largest mask of :func:`_bitslice_split` in words: totals up to ``64 * _SLICE_WORDS`` are
split bit-sliced, larger ones halved first."""
_SLICE_MAX_N = 64 * _SLICE_WORDS


def _split_equal(rng, total, depth):
    """Split counts ``total`` (P,) uint64 into ``2**depth`` equal-mean parts: int64 (2**depth, P).

    The parts of a Poisson total so split are independent Poisson, each of a ``2**-depth``
    share of its mean (Poisson splitting).  Parts are halved (:func:`_binomial_half`) while
    some exceed :data:`_SLICE_MAX_N`, then split bit-sliced (:func:`_bitslice_split`); points
    are grouped by the number of halvings their total needs, so small totals are not halved
    for large ones.
    """
    if depth == 0:
        return total.view(np.int64)[None, :].copy()
    n_max = int(total.max(initial=0))
    if n_max <= _SLICE_MAX_N:
        return _bitslice_split(rng, total, depth)
    levels = np.ceil(np.log2(np.maximum(total, 1) / _SLICE_MAX_N)).clip(0, depth).astype(np.int8)
    kinds = np.unique(levels)
    if kinds.size == 1:
        return _halve_then_slice(rng, total, depth)
    out = np.empty((1 << depth, total.size), dtype=np.int64)
    for k in kinds:
        sel = np.flatnonzero(levels == k)
        out[:, sel] = _halve_then_slice(rng, total[sel], depth)
    return out


def _halve_then_slice(rng, total, depth):
    """:func:`_split_equal` for points of similar totals: halve all while any exceeds
    :data:`_SLICE_MAX_N`."""
    arr = total[None, :]
    while depth and int(arr.max(initial=0)) > _SLICE_MAX_N:
        left = _binomial_half(rng, arr)
        arr = np.concatenate((left, arr - left), axis=0)
        depth -= 1
    if not depth:
        return arr.view(np.int64)
    k = arr.shape[0]
    return _bitslice_split(rng, arr.reshape(-1), depth).reshape((1 << depth) * k, -1)


def _run_blocks(n_runs):
    """Consecutive run blocks of power-of-two length covering ``n_runs``: [(start, log2 len)]."""
    out, r0 = [], 0
    for b in range(int(n_runs).bit_length() - 1, -1, -1):
        if n_runs >> b & 1:
            out.append((r0, b))
            r0 += 1 << b
    return out


_CELLS_PER_CHUNK = 1 << 20
"""Table entries (points x runs x cells) drawn at once: bounds the work arrays (~8 MB)."""


_DIRECT_MIN_MEAN = 96.0
"""Cells whose common block mean exceeds this are drawn one Poisson each, not split."""

_SPREAD_MAX_EVENTS = 4.0
"""Largest mean number of run-to-run excess events of a group block placed one by one;
points above it draw each run's group total on its own."""

_BLOCK_TOTAL_MAX = 256.0
"""Points whose run block would hold more than this many counts (of one group) draw each
run's group total instead: above it a Poisson draw per run costs less than the coin flips
the block needs to tell its runs apart."""


def equal_mean_groups(settings, rotation_rad=0.0, pairs=False):
    """Partition the cells of a table into groups of equal mean.

    Full tables (flat index over nA*nB*2*2): cells ``(i, j, oa, ob)`` have mean
    ``w_ij (T (1 + oa ob V e_ij) + A)`` with ``w_ij = pa_i pb_j / 4`` and ``e_ij`` the
    unit-visibility correlator.  Pair tables (``pairs=True``, flat index over nA*nB*2, see
    :func:`sample_tables`): cell ``(i, j, 0)`` counts ``++`` and ``--`` together, mean
    ``2 w_ij (T (1 + V e_ij) + A)``, and ``(i, j, 1)`` counts ``+-`` and ``-+``.  Cells
    with equal ``(w, ee)`` (mean ``w (T (1 + V ee) + A)``) have equal means for every T,
    A, V.  Returns a list of ``(cells, w, ee)``; every group has a power-of-two size
    (larger classes are cut into such chunks), so a group total can be split into its
    cells by fair coin splits.  A scalar ``rotation_rad`` gives scalar ``ee``; an array
    rotation gives the always-equal pairs ``{++, --}`` and ``{+-, -+}`` (single cells of
    pair tables) with ``ee`` arrays of the rotation's shape.
    """
    rot = np.asarray(rotation_rad, dtype=float)
    na, nb = settings.n_a, settings.n_b
    w = np.asarray(settings.probs_a)[:, None] * np.asarray(settings.probs_b)[None, :] / 4.0
    if rot.size != 1:
        e = correlation(settings, 1.0, rot)
        groups = []
        for i in range(na):
            for j in range(nb):
                if pairs:
                    base = (i * nb + j) * 2
                    groups.append((np.array([base]), 2.0 * w[i, j], e[..., i, j]))
                    groups.append((np.array([base + 1]), 2.0 * w[i, j], -e[..., i, j]))
                else:
                    base = (i * nb + j) * 4
                    groups.append((np.array([base, base + 3]), w[i, j], e[..., i, j]))
                    groups.append((np.array([base + 1, base + 2]), w[i, j], -e[..., i, j]))
        return groups
    e = correlation(settings, 1.0, float(rot.reshape(-1)[0]))
    if pairs:
        ee = (e[..., None] * np.array([1.0, -1.0])).ravel()
        ww = np.broadcast_to(2.0 * w[..., None], e.shape + (2,)).ravel()
    else:
        ee = (e[..., None, None] * np.array([[1.0, -1.0], [-1.0, 1.0]])).ravel()
        ww = np.broadcast_to(w[..., None, None], e.shape + (2, 2)).ravel()
    classes = {}
    for c, key in enumerate(zip(np.round(ww, 14) + 0.0, np.round(ee, 12) + 0.0)):
        classes.setdefault(key, []).append(c)
    groups = []
    for (wk, ek), cells in classes.items():
        while cells:
            size = 1 << (len(cells).bit_length() - 1)
            groups.append((np.array(cells[:size]), ww[cells[0]], ee[cells[0]]))
            cells = cells[size:]
    return groups


def sample_cells(rng, group_means, groups, n_cells):
    """Independent Poisson draws for every cell and run, exactly in law: int64 (P, R, n_cells),
    stored cell-major (a transposed view of a C-ordered (n_cells, R, P) array).

    ``group_means[k]`` (P, R) is the mean of each cell of group ``groups[k]`` (a power-of-two
    set of cells of equal mean) in each of R runs of P points.  Runs are taken in
    power-of-two blocks (:func:`_run_blocks`), each drawn by :func:`_sample_blocks` for all
    groups of one size at once.
    """
    p_n, r_n = group_means[0].shape
    out = np.empty((n_cells, r_n, p_n), dtype=np.int64)  # cell-major: leaves are rows
    blocks = _run_blocks(r_n)
    by_size = {}
    for k, g in enumerate(groups):
        by_size.setdefault(int(g.size), []).append(k)
    step = max(1, _CELLS_PER_CHUNK // (r_n * n_cells))
    for p0 in range(0, p_n, step):
        p1 = min(p_n, p0 + step)
        pc = p1 - p0
        tmp = out[:, :, p0:p1]
        for r0, b in blocks:
            nb = 1 << b
            for size, ks in by_size.items():
                lam = np.concatenate([group_means[k][p0:p1, r0:r0 + nb] for k in ks])
                leaves = _sample_blocks(rng, lam, size.bit_length() - 1, b)
                for gi, k in enumerate(ks):
                    tmp[groups[k], r0:r0 + nb] = leaves[:, :, gi * pc:(gi + 1) * pc]
    return out.transpose(2, 1, 0)  # (P, R, cells), stored cell-major


def _sample_blocks(rng, lam, a, b):
    """Cells of run blocks: int64 (2**a, 2**b, V) for ``lam`` (V, 2**b), the cell mean in each
    run of V blocks of ``2**a`` equal cells, exactly in law.

    The smallest mean over a block's runs is common to all its ``cells x runs`` leaves: one
    Poisson total per block, split into the leaves (:func:`_split_equal`).  What the runs have
    above it (the geometry moving over a block) is a sparse Poisson excess: its events are
    drawn in total and placed on runs with probabilities proportional to each run's excess,
    and on the cells uniformly (:func:`_place_excess`).  Where that excess is large each run's
    total is drawn and split on its own, and where the common mean is large every leaf is
    drawn on its own.  Every part is independent Poisson, so each cell is Poisson with its
    mean, independently of the others.
    """
    v_n, nb = lam.shape
    size = 1 << a
    base = lam.min(axis=1)
    excess = lam - base[:, None]
    spread = excess.sum(axis=1) * size
    moving = spread > _SPREAD_MAX_EVENTS  # means changing fast over the block: run by run
    big = (base > _DIRECT_MIN_MEAN) & ~moving  # large means: one Poisson draw per leaf
    if big.all():
        return rng.poisson(base, size=(size, nb, v_n))
    # a block total costs b more coin flips per item than each run's own total: for large
    # block totals a Poisson draw per run is cheaper
    direct = moving | ((base * (size << b) > _BLOCK_TOTAL_MAX) & ~big) if b else moving
    if direct.all():
        per_run = np.ascontiguousarray(lam.T).reshape(-1) * size  # (run, block) order
        return _split_equal(rng, rng.poisson(per_run).view(np.uint64), a).reshape(size, nb, v_n)
    rest = np.where(direct | big, 0.0, base) if (direct.any() or big.any()) else base
    tot = rng.poisson(rest * (1 << (a + b))).view(np.uint64)
    leaves = _split_equal(rng, tot, a + b).reshape(size, nb, v_n)
    if big.any():
        bi = np.flatnonzero(big)
        leaves[:, :, bi] = rng.poisson(base[bi], size=(size, nb, bi.size))
    if direct.any():
        di = np.flatnonzero(direct)
        per_run = np.ascontiguousarray(lam[di].T).reshape(-1) * size  # (run, block) order
        split = _split_equal(rng, rng.poisson(per_run).view(np.uint64), a)
        leaves[:, :, di] = split.reshape(size, nb, di.size)
        spread = np.where(direct, 0.0, spread)
    if spread.any():
        _place_excess(rng, leaves, excess, spread)
    return leaves


def _place_excess(rng, leaves, excess, spread):
    """Add a Poisson excess to ``leaves`` (cells, runs, V): per block ``Poisson(spread)``
    events, each on run ``r`` with probability ``excess[:, r] / excess.sum(1)`` and on a
    cell uniformly (Poisson thinning)."""
    n_ev = rng.poisson(spread)
    pts = np.repeat(np.arange(n_ev.size), n_ev)
    if not pts.size:
        return
    cum = np.cumsum(excess[pts], axis=1)
    u = rng.random(pts.size) * cum[:, -1]
    run = np.minimum((cum <= u[:, None]).sum(axis=1), excess.shape[1] - 1)
    cell = rng.integers(0, leaves.shape[0], pts.size)
    np.add.at(leaves, (cell, run, pts), 1)

