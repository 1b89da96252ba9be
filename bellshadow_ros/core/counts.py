"""Count level: coincidence tables drawn directly from their law (physics contract §7).

Rates (shared with the click level and the tests): a link has per-end
transmittances ``eta_a``, ``eta_b`` (probability that each photon of a pair
gives a click at that end), noise click rates ``noise_a_hz``,
``noise_b_hz``, pair rate ``R = source_rate_hz`` and coincidence window
``tau_c_s``.  Two accidental models (:data:`ACCIDENTAL_MODELS`):

``"physical"`` (default)
    Singles ``S_X = R eta_X + n_X``; true coincidences
    ``T = R eta_A eta_B w`` with ``w`` the fraction of true pairs inside the
    window given Gaussian timing jitter (1 without jitter); accidentals
    ``A = S_A S_B tau_c``: every uncorrelated click pair inside the window,
    multi-pair included (``R tau_c`` = 1 % at 10 MHz, 1 ns caps V near 0.99).
    First order in ``S_X tau_c`` (the click level's double-click merging and
    the one-to-one pairing change counts at order ``S_X tau_c``).

``"paper"``
    The paper's time-step model: time step ``tau_c = 1/R`` (the ``tau_c_s``
    argument is ignored), one pair per step, accidentals only from a noise
    click coinciding with a photon or another noise click:
    ``A = eta_A n_B + eta_B n_A + n_A n_B / R`` (Hz), no multi-pair term;
    ``T = R eta_A eta_B``; no jitter.

A true pair's outcomes follow the Born rule for a singlet of visibility V
(:func:`bell.true_pair_outcome_probabilities`); accidental outcomes are
uniform.  Settings are picked independently at each end with the
:class:`bell.Settings` probabilities.  So each cell ``(i, j, oa, ob)`` of a
run's table is Poisson with mean
``t_acq pa_i pb_j (T (1 + oa ob E_ij) / 4 + A / 4)``, independently of the
other cells (Poisson splitting; equivalent in law to a Poisson total and a
multinomial split).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.special import erf

from .bell import Settings, correlation
from .channel import _check_nonneg, _check_probability
from .randbits import random_words

ACCIDENTAL_MODELS = ("physical", "paper")


class Rates(NamedTuple):
    """Rates of one link (Hz), arrays broadcast over the inputs' shape."""
    true_hz: np.ndarray
    accidental_hz: np.ndarray
    singles_a_hz: np.ndarray
    singles_b_hz: np.ndarray


class LinkBudget(NamedTuple):
    """A link as count-level data: per-end transmittance, noise rate (Hz), source visibility."""
    eta_a: np.ndarray
    eta_b: np.ndarray
    noise_a_hz: np.ndarray
    noise_b_hz: np.ndarray
    visibility: np.ndarray = 1.0


class SwapBudget(NamedTuple):
    """Two single downlinks joined by an entanglement swap of success probability ``p_sw``."""
    a: LinkBudget
    b: LinkBudget
    p_sw: np.ndarray


def window_efficiency(tau_c_s, jitter_a_s=0.0, jitter_b_s=0.0):
    """Probability that a true pair's two clicks lie within ``tau_c_s / 2``.

    With independent Gaussian jitters of std ``jitter_a_s``, ``jitter_b_s``
    the time difference is Gaussian with ``sigma = hypot(ja, jb)``; the
    result is ``erf(tau_c / (2 sqrt 2 sigma))`` (1 without jitter).
    """
    tau = _check_nonneg("tau_c_s", tau_c_s)
    sig = np.hypot(_check_nonneg("jitter_a_s", jitter_a_s), _check_nonneg("jitter_b_s", jitter_b_s))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sig > 0, erf(tau / (2.0 * np.sqrt(2.0) * np.where(sig > 0, sig, 1.0))), 1.0)


def coincidence_rates(eta_a, eta_b, noise_a_hz=0.0, noise_b_hz=0.0, source_rate_hz=1e7,
                      tau_c_s=1e-9, model="physical", jitter_a_s=0.0, jitter_b_s=0.0):
    """True and accidental coincidence rates and singles of a link, as :class:`Rates`.

    See the module docstring for both models.  All inputs broadcast.
    """
    ea = _check_probability("eta_a", eta_a)
    eb = _check_probability("eta_b", eta_b)
    na = _check_nonneg("noise_a_hz", noise_a_hz)
    nb = _check_nonneg("noise_b_hz", noise_b_hz)
    r = _check_nonneg("source_rate_hz", source_rate_hz)
    tau = _check_nonneg("tau_c_s", tau_c_s)
    sa = r * ea + na
    sb = r * eb + nb
    if model == "physical":
        true = r * ea * eb * window_efficiency(tau, jitter_a_s, jitter_b_s)
        acc = sa * sb * tau
    elif model == "paper":
        if np.any(r <= 0):
            raise ValueError("source_rate_hz must be > 0 in the paper model (time step 1/R)")
        true = r * ea * eb
        acc = ea * nb + eb * na + na * nb / r
    else:
        raise ValueError(f"model must be one of {ACCIDENTAL_MODELS}, got {model!r}")
    return Rates(true, acc, sa, sb)


def expected_visibility(rates, visibility=1.0):
    """Visibility of the coincidences, ``V0 T / (T + A)`` (NaN if no coincidences)."""
    t, a = np.asarray(rates.true_hz), np.asarray(rates.accidental_hz)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(visibility) * t / (t + a)


def half_cell_means(true_counts, acc_counts, settings, visibility=1.0, rotation_rad=0.0):
    """Mean counts of one ``++`` (= ``--``) cell and one ``+-`` (= ``-+``) cell.

    ``true_counts`` / ``acc_counts``: mean true and accidental coincidences
    per run (any shape ``(...)``).  Returns an array ``(..., nA, nB, 2)``:
    ``[..., 0]`` the mean of each equal-outcome cell, ``[..., 1]`` of each
    opposite-outcome cell.
    """
    e = correlation(settings, visibility, rotation_rad)
    pa = np.asarray(settings.probs_a)[:, None]
    pb = np.asarray(settings.probs_b)[None, :]
    t = np.asarray(true_counts, dtype=float)[..., None, None]
    a = np.asarray(acc_counts, dtype=float)[..., None, None]
    w = pa * pb / 4.0
    same = w * (t * (1.0 + e) + a)
    diff = w * (t * (1.0 - e) + a)
    return np.stack(np.broadcast_arrays(same, diff), axis=-1)


def cell_means(true_counts, acc_counts, settings, visibility=1.0, rotation_rad=0.0):
    """Mean count of every cell, shape (..., nA, nB, 2, 2) (see :func:`half_cell_means`)."""
    h = half_cell_means(true_counts, acc_counts, settings, visibility, rotation_rad)
    out = np.empty(h.shape[:-1] + (2, 2))
    out[..., 0, 0] = out[..., 1, 1] = h[..., 0]
    out[..., 0, 1] = out[..., 1, 0] = h[..., 1]
    return out


_POPCOUNT_MAX_N = 512
"""Largest ``n`` split by popcount of random words (8 words); larger ``n`` use ``rng.binomial``."""


def _binomial_half(rng, n):
    """Binomial(n, 1/2) for a uint64 array ``n``: the popcount of ``n`` random bits, exactly.

    Word ``k`` of 64 raw bits is masked to ``min(n - 64 k, 64)`` bits; ``n`` above
    :data:`_POPCOUNT_MAX_N` (rare by construction) is drawn by ``rng.binomial``.
    Returns uint64 of ``n``'s shape.
    """
    flat = n.reshape(-1)
    one = np.uint64(1)
    n_max = int(flat.max(initial=0))
    if n_max <= 64:
        bits = random_words(rng, flat.size)
        bits &= np.left_shift(one, flat) - one  # 1 << 64 == 0: all ones
        return np.bitwise_count(bits).astype(np.uint64).reshape(n.shape)
    out = np.empty(flat.size, dtype=np.uint64)
    huge = flat > _POPCOUNT_MAX_N
    rest = flat
    if n_max > _POPCOUNT_MAX_N:
        out[huge] = rng.binomial(flat[huge].astype(np.int64), 0.5)
        rest = np.where(huge, np.uint64(0), flat)
        n_max = int(rest.max(initial=0))
    # words every element fills completely need no mask
    full = int(rest[~huge].min(initial=n_max)) // 64 if n_max else 0
    cnt = np.zeros(flat.size, dtype=np.uint64)
    if full:
        cnt += np.bitwise_count(random_words(rng, (full, flat.size))).sum(
            axis=0, dtype=np.uint64)
    n_words = -(-n_max // 64) - full
    if n_words:
        bits = random_words(rng, (n_words, flat.size))
        valid = rest.astype(np.int64)[None, :] - 64 * (full + np.arange(n_words))[:, None]
        np.maximum(valid, 0, out=valid)
        np.minimum(valid, 64, out=valid)
        bits &= np.left_shift(one, valid.view(np.uint64)) - one
        cnt += np.bitwise_count(bits).sum(axis=0, dtype=np.uint64)
    np.copyto(out, cnt, where=~huge)
    return out.reshape(n.shape)


def _bitslice_split(rng, n, depth):
    """Split ``n`` (P,) uint64 items, all ``<= 64``, into ``2**depth`` parts uniformly: int64
    (2**depth, P).  Item ``i`` of a point is bit ``i`` of a mask; each level draws one random
    word per point and sends every item left or right by its bit (disjoint bits, independent)."""
    p_n = n.size
    one = np.uint64(1)
    buf = np.empty((2 << depth, p_n), dtype=np.uint64)
    cur = buf[:1]
    np.subtract(np.left_shift(one, n), one, out=cur[0])  # n == 64: 1 << 64 == 0, all ones
    free = buf[1:]
    for level in range(depth):
        k = 1 << level
        nxt, free = free[: 2 * k], free[2 * k:]
        np.bitwise_and(cur, random_words(rng, p_n), out=nxt[:k])
        np.bitwise_xor(cur, nxt[:k], out=nxt[k:])
        cur = nxt
    out = np.empty(cur.shape, dtype=np.int64)
    np.bitwise_count(cur, out=out)
    return out


def _split_equal(rng, total, depth):
    """Split counts ``total`` (P,) uint64 into ``2**depth`` equal-mean parts: int64 (2**depth, P).

    The parts of a Poisson total so split are independent Poisson, each of a ``2**-depth``
    share of its mean (Poisson splitting).  Parts are halved (:func:`_binomial_half`) while
    some exceed 64, then split bit-sliced (:func:`_bitslice_split`); points are grouped by
    the number of halvings their total needs, so small totals are not halved for large ones.
    """
    if depth == 0:
        return total.view(np.int64)[None, :].copy()
    n_max = int(total.max(initial=0))
    if n_max <= 64:
        return _bitslice_split(rng, total, depth)
    levels = np.ceil(np.log2(np.maximum(total, 1) / 64.0)).clip(0, depth).astype(np.int8)
    kinds = np.unique(levels)
    if kinds.size == 1:
        return _halve_then_slice(rng, total, depth)
    out = np.empty((1 << depth, total.size), dtype=np.int64)
    for k in kinds:
        sel = np.flatnonzero(levels == k)
        out[:, sel] = _halve_then_slice(rng, total[sel], depth)
    return out


def _halve_then_slice(rng, total, depth):
    """:func:`_split_equal` for points of similar totals: halve all while any exceeds 64."""
    arr = total[None, :]
    while depth and int(arr.max(initial=0)) > 64:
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


_DIRECT_MIN_MEAN = 64.0
"""Cells whose common block mean exceeds this are drawn one Poisson each, not split."""

_SPREAD_MAX_EVENTS = 4.0
"""Largest mean number of run-to-run excess events of a group block placed one by one;
points above it draw each run's group total on its own."""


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


def _sample_cells(rng, group_means, groups, n_cells):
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
    direct = spread > _SPREAD_MAX_EVENTS  # means changing fast over the block: run by run
    big = (base > _DIRECT_MIN_MEAN) & ~direct  # large means: one Poisson draw per leaf
    if big.all():
        return rng.poisson(base, size=(size, nb, v_n))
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


def _check_n_runs(n_runs):
    if isinstance(n_runs, bool) or int(n_runs) != n_runs or n_runs < 1:
        raise ValueError(f"n_runs must be a positive integer, got {n_runs!r}")
    return int(n_runs)


def _runs_shape(arrays, n_runs, per_run):
    """Broadcast inputs; with ``per_run`` their last axis is the runs axis."""
    b = np.broadcast_shapes(*(np.shape(x) for x in arrays))
    if per_run:
        if len(b) == 0 or b[-1] not in (1, n_runs):
            raise ValueError(
                f"per_run=True: inputs need a trailing runs axis of length 1 or n_runs={n_runs}, "
                f"got broadcast shape {b}")
        return b[:-1] + (n_runs,)
    return b + (n_runs,)


def sample_tables(rng, eta_a, eta_b, noise_a_hz, noise_b_hz, t_acq_s, n_runs,
                  settings=None, source_rate_hz=1e7, tau_c_s=1e-9, model="physical",
                  visibility=1.0, rotation_rad=0.0, jitter_a_s=0.0, jitter_b_s=0.0,
                  per_run=False, pairs=False):
    """Draw ``n_runs`` coincidence tables per link: int64 (..., n_runs, nA, nB, 2, 2).

    ``eta_a``, ``eta_b``, ``noise_a_hz``, ``noise_b_hz``, ``t_acq_s``,
    ``visibility``, ``rotation_rad`` broadcast to a batch shape ``(...)``
    (e.g. a whole grid), and every run of every link is drawn at once.
    Geometry moving between runs: pass ``per_run=True`` and give the inputs
    a trailing runs axis (length ``n_runs``, or 1 for a quantity constant
    over the runs); the batch shape is then the leading axes.
    ``settings`` defaults to :meth:`Settings.chsh`; ``model`` is
    ``"physical"`` or ``"paper"`` (module docstring).  Every draw comes from
    ``rng`` (a ``numpy.random.Generator``).

    The result is stored cell-major (each cell's counts over all runs and links contiguous, as
    :func:`bell.bell_test` reads them); ``np.ascontiguousarray`` gives a C-ordered copy.

    ``pairs=True`` draws *pair tables* (..., n_runs, nA, nB, 2) instead: per setting pair
    the equal-outcome count (``++`` plus ``--``) and the opposite-outcome count (``+-``
    plus ``-+``).  These are sums of the full table's cells, drawn directly (a sum of
    independent Poisson cells is Poisson), so every statistic of a Bell test (S, QBER,
    coincidences: :func:`bell.bell_test` with ``pairs=True``) has the same law, at half
    the draws.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    n_runs = _check_n_runs(n_runs)
    settings = Settings.chsh() if settings is None else settings
    t_acq = _check_nonneg("t_acq_s", t_acq_s)
    v = _check_nonneg("visibility", visibility)
    if (v > 1).any():
        raise ValueError("visibility must be in [0, 1]")
    rot = np.asarray(rotation_rad, dtype=float)
    if np.isnan(rot).any():
        raise ValueError("rotation_rad contains NaN")
    rates = coincidence_rates(eta_a, eta_b, noise_a_hz, noise_b_hz, source_rate_hz, tau_c_s,
                              model, jitter_a_s, jitter_b_s)
    shape = _runs_shape((rates.true_hz, rates.accidental_hz, t_acq, v, rot), n_runs, per_run)
    if not per_run:
        expand = lambda x: np.asarray(x)[..., None]
        t_true, t_acc = expand(rates.true_hz * t_acq), expand(rates.accidental_hz * t_acq)
        v, rot = expand(v), expand(rot)
    else:
        t_true, t_acc = rates.true_hz * t_acq, rates.accidental_hz * t_acq
    cells = (settings.n_a, settings.n_b, 2) if pairs else (settings.n_a, settings.n_b, 2, 2)
    groups = equal_mean_groups(settings, rot if rot.size != 1 else float(rot.reshape(-1)[0]),
                               pairs)
    means = []
    for cells_g, w, ee in groups:
        lam = w * (t_true * (1.0 + v * ee) + t_acc)
        means.append(np.broadcast_to(lam, shape).reshape(-1, n_runs))
    out = _sample_cells(rng, means, [g for g, _, _ in groups], int(np.prod(cells)))
    return out.reshape(shape + cells)


def sample_budget_tables(rng, budget, t_acq_s, n_runs, settings=None, source_rate_hz=1e7,
                         tau_c_s=1e-9, model="physical", per_run=False, **kw):
    """:func:`sample_tables` for a :class:`LinkBudget` (or :func:`sample_swap_tables` for a :class:`SwapBudget`)."""
    if isinstance(budget, SwapBudget):
        return sample_swap_tables(rng, budget, t_acq_s, n_runs, settings, source_rate_hz,
                                  tau_c_s, model, per_run=per_run)
    return sample_tables(rng, budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
                         t_acq_s, n_runs, settings, source_rate_hz, tau_c_s, model,
                         visibility=budget.visibility, per_run=per_run, **kw)


def swap_pair_law(budget, t_acq_s, source_rate_hz=1e7, tau_c_s=1e-9, model="physical"):
    """Per-run means of heralded pairs of both downlinks and the swapped visibility.

    Each downlink X is a single downlink (:class:`LinkBudget`) delivering
    heralded satellite-ground pairs at ``T_X + A_X`` per second with
    visibility ``V_X = V0_X T_X / (T_X + A_X)``.  Returns
    ``(mu_a, mu_b, v_swap)`` with ``mu_X = (T_X + A_X) t_acq`` and
    ``v_swap = p_sw V_a V_b``.
    """
    out = []
    for link in (budget.a, budget.b):
        r = coincidence_rates(link.eta_a, link.eta_b, link.noise_a_hz, link.noise_b_hz,
                              source_rate_hz, tau_c_s, model)
        mu = (r.true_hz + r.accidental_hz) * _check_nonneg("t_acq_s", t_acq_s)
        out.append((mu, np.nan_to_num(expected_visibility(r, link.visibility))))
    p_sw = _check_probability("p_sw", budget.p_sw)
    (mu_a, v_a), (mu_b, v_b) = out
    return mu_a, mu_b, p_sw * v_a * v_b


def sample_swap_tables(rng, budget, t_acq_s, n_runs, settings=None, source_rate_hz=1e7,
                       tau_c_s=1e-9, model="physical", per_run=False):
    """Tables of the swap scenario (contract §5.4), int64 (..., n_runs, nA, nB, 2, 2).

    Both downlinks must deliver within one run (``t_acq_s`` = memory
    coherence time): per run ``N_a ~ Poisson(mu_a)``, ``N_b ~
    Poisson(mu_b)`` heralded pairs (:func:`swap_pair_law`) and
    ``min(N_a, N_b)`` swaps.  A swap succeeds with probability ``p_sw``;
    a failed swap delivers an uncorrelated pair, so the swapped pairs have
    visibility ``p_sw V_a V_b`` and S scales with ``p_sw``.  The
    ``min(N_a, N_b)`` pairs are split multinomially over settings and
    outcomes (ground settings picked per detection).  ``per_run`` as in
    :func:`sample_tables`.
    """
    n_runs = _check_n_runs(n_runs)
    settings = Settings.chsh() if settings is None else settings
    mu_a, mu_b, v = swap_pair_law(budget, t_acq_s, source_rate_hz, tau_c_s, model)
    shape = _runs_shape((mu_a, mu_b, v), n_runs, per_run)
    if not per_run:
        mu_a, mu_b, v = (np.asarray(x)[..., None] for x in (mu_a, mu_b, v))
    mu_a, mu_b, v = (np.broadcast_to(x, shape) for x in (mu_a, mu_b, v))
    n = np.minimum(rng.poisson(mu_a), rng.poisson(mu_b))
    from .bell import true_pair_outcome_probabilities
    p = true_pair_outcome_probabilities(settings, v)
    p = p * (np.asarray(settings.probs_a)[:, None] * np.asarray(settings.probs_b)[None, :])[..., None, None]
    flat = p.reshape(shape + (-1,))
    flat = flat / flat.sum(axis=-1, keepdims=True)
    tab = rng.multinomial(n, flat)
    return tab.reshape(shape + (settings.n_a, settings.n_b, 2, 2)).astype(np.int64)
