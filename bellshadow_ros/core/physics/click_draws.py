"""The random draws of click level (:mod:`.clicks`), for many windows at once.

Each window draws from its own generator, in the order :mod:`.clicks` documents; the
arithmetic on the draws is done on all windows together.  Sorted uniform times come from
normalised cumulative sums of exponentials (each ``-log(1 - U)``); the A clicks whose pair
is also detected at B are picked by geometric gaps between Bernoulli successes; settings
with dyadic probabilities (e.g. uniform over 2 or 4 settings) and the uniform outcome come
from one random byte per click, other probabilities from a uniform per click.
"""

from __future__ import annotations

import math
from functools import lru_cache
from itertools import accumulate

import numpy as np

from .bell import true_pair_outcome_probabilities
from .randbits import random_outcomes, random_words

_ROUND_MAGIC = 1.5 * 2.0 ** 52          # x + this, for |x| < 2**51, rounds x to an integer
_ROUND_MAGIC_BITS = int(np.float64(_ROUND_MAGIC).view(np.int64))


def segment_ids(lengths):
    """Segment index of every element of consecutive segments of ``lengths``: intp."""
    return np.repeat(np.arange(lengths.size), lengths)


_ARANGE1 = np.arange(1, 1, dtype=np.int64)


def arange1(m):
    """``1 .. m`` (int64, read-only; a view of a cached array)."""
    global _ARANGE1
    if _ARANGE1.size < m:
        a = np.arange(1, max(m, 2 * _ARANGE1.size) + 1, dtype=np.int64)
        a.setflags(write=False)
        _ARANGE1 = a
    return _ARANGE1[:m]


def bounds(lengths):
    """``[0, l0, l0 + l1, ...]``: where each of consecutive segments of ``lengths`` starts
    (and, last, their total), Python ints."""
    return [0, *accumulate(lengths)]


def round_ps(x, lo=None, hi=None, add_ps=0):
    """``x`` (float ps; overwritten) rounded to the nearest ps (ties to even, as ``np.rint``),
    plus the integer ``add_ps``: int64, a view of ``x``'s buffer when ``|x| < 2**50`` (adding
    1.5 * 2**52 rounds to an integer whose bits are those of the constant plus the integer).
    ``lo`` / ``hi``, when given, bound ``x`` (e.g. its ends when it is sorted): then ``x`` is
    not searched."""
    if lo is None:
        small = not x.size or np.abs(x).max() < 2.0 ** 50
    else:
        small = hi < 2.0 ** 50 and lo > -2.0 ** 50
    if small:
        x += _ROUND_MAGIC
        out = x.view(np.int64)
        if -2 ** 63 <= _ROUND_MAGIC_BITS - add_ps < 2 ** 63:
            out -= _ROUND_MAGIC_BITS - add_ps
        else:
            out -= _ROUND_MAGIC_BITS
            out += add_ps
        return out
    np.rint(x, out=x)
    out = x.astype(np.int64)
    if add_ps:
        out += add_ps
    return out


def gap_count(n, p):
    """How many geometric gaps a window of ``n`` trials of success probability ``p`` draws
    first: the mean number of successes + 6 sigma + 16 (rarely short: then it draws on)."""
    mean = n * p
    return int(mean + 6.0 * math.sqrt(mean) + 16)


def _gap_sums(g, n, inv_log_q, steps):
    """Positions (1-based) of the successes from gaps ``g`` (uniforms; overwritten): int64.

    Geometric by inversion, ``1 + floor(E / -log(1 - p))`` with ``E = -log(1 - U)``
    (``P(gap > k) = (1 - p)**k``).  A gap beyond ``n`` ends the successes within ``n``:
    clipping it changes nothing below ``n`` and keeps the sums far from int64 overflow.
    """
    np.subtract(1.0, g, out=g)
    np.log(g, out=g)
    g *= inv_log_q
    np.minimum(g, n, out=g)
    gi = g.astype(np.int64)
    gi.cumsum(out=gi)
    gi += steps
    return gi


def bernoulli_successes(rngs, gap, len_g, n_trials, p):
    """The successes of each window's ``n_trials[k]`` iid Bernoulli(``p[k]``) trials.

    ``gap``: the windows' first ``len_g[k]`` uniforms (:func:`gap_count`; 0 where ``p`` is 0
    or 1), concatenated (overwritten); a window whose gaps end before its last trial draws
    on from ``rngs[k]``, ``len_g[k]`` at a time (``len_g``, ``n_trials``, ``p``: Python
    numbers, one per window).  Returns ``(window, index)`` of every success, sorted by window
    then index (int64; ``window`` is None in a batch of one).
    """
    n_w = len(rngs)
    parts = []
    if gap.size:
        inv_log_q = [1.0 / math.log1p(-p[k]) if len_g[k] else 0.0 for k in range(n_w)]
        np.subtract(1.0, gap, out=gap)
        np.log(gap, out=gap)
        if n_w == 1:
            gap *= inv_log_q[0]
            np.minimum(gap, float(n_trials[0]), out=gap)
        else:
            lg, nt = np.asarray(len_g, dtype=np.int64), np.asarray(n_trials, dtype=np.int64)
            gw = segment_ids(lg)
            gap *= np.array(inv_log_q)[gw]
            np.minimum(gap, nt[gw].astype(float), out=gap)
        gi = gap.astype(np.int64)
        gi.cumsum(out=gi)
        gg = bounds(len_g)
        if n_w == 1:
            gi += arange1(gi.size)
            short = [0] if gi[-1] < n_trials[0] else []
            if not short:
                parts.append((None, gi[:gi.searchsorted(n_trials[0], side="right")] - 1))
        else:
            end_g = np.array(gg[1:])
            start_g = end_g - lg
            before = np.concatenate(([0], gi[end_g[:-1] - 1]))
            gi -= np.repeat(np.where(lg > 0, before, 0), lg)  # integer: exact per window
            gi += np.arange(1, gi.size + 1) - np.repeat(start_g, lg)
            short = np.flatnonzero((lg > 0) & (gi[np.maximum(end_g - 1, 0)] < nt)).tolist()
            keep = gi <= nt[gw]
            if short:
                keep[np.isin(gw, short)] = False
            kept = np.flatnonzero(keep)
            parts.append((gw[kept], gi[kept] - 1))
        for k in short:  # rare: draw on until past the last trial
            pos = gi[gg[k]:gg[k + 1]].copy()
            n, m = int(n_trials[k]), int(len_g[k])
            while pos[-1] < n:
                more = _gap_sums(rngs[k].random(m), n, inv_log_q[k], arange1(m))
                more += pos[-1]
                pos = np.concatenate((pos, more))
            pos = pos[:pos.searchsorted(n, side="right")] - 1
            parts.append((np.full(pos.size, k) if n_w > 1 else None, pos))
    for k in range(n_w):
        if p[k] >= 1.0 and n_trials[k] > 0:
            n = int(n_trials[k])
            parts.append((np.full(n, k) if n_w > 1 else None, np.arange(n)))
    if len(parts) == 1:
        return parts[0]
    if not parts:
        return (np.empty(0, dtype=np.int64) if n_w > 1 else None), np.empty(0, dtype=np.int64)
    bw = np.concatenate([b[0] for b in parts])
    bpos = np.concatenate([b[1] for b in parts])
    order = np.lexsort((bpos, bw))
    return bw[order], bpos[order]


@lru_cache(maxsize=64)
def _setting_sampler(probs):
    """How to draw settings with ``probs``: ``(bits, lut, cum)``.

    Dyadic probabilities ``k / 2**bits`` (``bits <= 7``, e.g. uniform over 1, 2, 4, 8
    ... settings) are drawn exactly from ``bits`` random bits (``lut`` maps them to the
    setting, None when it is the identity); otherwise ``bits`` is None and ``cum`` holds
    the cumulative thresholds for a uniform draw.
    """
    p = np.asarray(probs, dtype=float)
    cum = np.cumsum(p)[:-1]
    for bits in range(0, 8):
        scaled = p * (1 << bits)
        if np.all(scaled == np.round(scaled)) and scaled.sum() == (1 << bits):
            counts = scaled.astype(np.int64)
            lut = np.repeat(np.arange(p.size, dtype=np.uint8), counts)
            if lut.size == p.size and (lut == np.arange(p.size)).all():
                lut = None
            else:
                lut.setflags(write=False)
            return bits, lut, cum
    return None, None, cum


class SettingDraws:
    """Settings (uint8, drawn with ``probs``) and uniform outcomes +1/-1 (int8) of the clicks
    of several windows: :meth:`draw` each window's from its generator, in window order, then
    :meth:`made` them all.

    With dyadic probabilities both come from one random byte per click (low bits: setting,
    top bit: outcome); otherwise the setting from a uniform and the outcome from a bit.
    """

    def __init__(self, probs):
        self.bits, self.lut, self.cum = _setting_sampler(tuple(probs))
        self.parts, self.outcomes = [], []

    def draw(self, rng, n):
        """Draw the settings and outcomes of ``n`` clicks from ``rng``."""
        if self.bits is None:
            self.parts.append(rng.random(n))
            self.outcomes.append(random_outcomes(rng, n))
        else:
            self.parts.append(random_words(rng, (n + 7) // 8).view(np.uint8)[:n])

    def made(self):
        """``(setting, outcome)`` of every click drawn, concatenated."""
        raw = (np.concatenate(self.parts) if len(self.parts) != 1 else self.parts[0]) \
            if self.parts else np.empty(0, dtype=np.uint8 if self.bits is not None else float)
        if self.bits is None:
            s = (raw >= self.cum[0]).astype(np.uint8)
            for c in self.cum[1:]:
                s += raw >= c
            o = (np.concatenate(self.outcomes) if self.outcomes
                 else np.empty(0, dtype=np.int8))
            return s, o
        if self.bits == 0:
            s = np.zeros(raw.size, dtype=np.uint8)
        else:
            s = raw & np.uint8((1 << self.bits) - 1)
            if self.lut is not None:
                s = self.lut[s]
        o = raw.view(np.int8) >> np.int8(7)    # top bit: 0 or -1 (arithmetic shift)
        o |= np.int8(1)                         # -> +1 or -1
        return s, o


@lru_cache(maxsize=64)
def p_same(settings, visibility, rotation_rad):
    """Born-rule ``P(same outcome | i, j)`` of a true pair, shape (nA, nB) (read-only)."""
    p = true_pair_outcome_probabilities(settings, visibility, rotation_rad)
    out = np.ascontiguousarray(p[..., 0, 0] + p[..., 1, 1])
    out.setflags(write=False)
    return out
