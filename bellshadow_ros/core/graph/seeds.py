"""Window generators by the thousand: the generator of :func:`.schedule.window_rng`,
``default_rng([seed, h, k, stream])``, for many windows at once, the same streams bit for bit.

``default_rng`` builds a ``SeedSequence`` (O'Neill's seed_seq hash of the entropy words into a
pool of four 32-bit words), draws the four 64-bit words that seed a ``PCG64``, and wraps it in a
``Generator``: some 11 us a window, more than the window's draws. Here the hash runs on numpy
columns, one row a window (:func:`pcg64_seeds`), and one ``PCG64`` is set to each window's state
in turn (:class:`WindowGenerators`). The arithmetic is numpy's own (its ``bit_generator.pyx``
and ``pcg64.c``, read for the constants); test_core_seeds checks states and draws against
``default_rng`` itself.
"""

from __future__ import annotations

import numpy as np

MASK32 = 0xFFFFFFFF
MASK128 = (1 << 128) - 1
# SeedSequence's hash constants (numpy.random.bit_generator)
INIT_A, MULT_A = 0x43B0D7E5, 0x931E8875
INIT_B, MULT_B = 0x8B51F9DD, 0x58F38DED
MIX_MULT_L, MIX_MULT_R = 0xCA01F9DD, 0x4973F715
XSHIFT = 16
POOL_SIZE = 4
#: PCG64's 128-bit LCG multiplier (numpy.random pcg64.h, PCG_DEFAULT_MULTIPLIER_128)
PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645


def _words(n: int) -> list:
    """A non-negative integer as SeedSequence reads it: 32-bit words, lowest first; 0 is
    one word."""
    n = int(n)
    if n < 0:
        raise ValueError(f"seed entropy must be >= 0, got {n}")
    out = [n & MASK32]
    n >>= 32
    while n:
        out.append(n & MASK32)
        n >>= 32
    return out


def _pool_state(entropy: np.ndarray) -> np.ndarray:
    """The four 64-bit words ``SeedSequence(row).generate_state(4, uint64)`` of each row of
    ``entropy`` (uint64 columns holding 32-bit words); shape (rows, 4)."""
    rows, n_words = entropy.shape
    hc = INIT_A

    def hashmix(v):
        nonlocal hc
        v = v ^ np.uint64(hc)
        hc = (hc * MULT_A) & MASK32
        v = (v * np.uint64(hc)) & np.uint64(MASK32)
        return v ^ (v >> np.uint64(XSHIFT))

    def mix(x, y):      # (L x - R y) mod 2**32: uint64 wraps at a multiple of 2**32
        r = (np.uint64(MIX_MULT_L) * x - np.uint64(MIX_MULT_R) * y) & np.uint64(MASK32)
        return r ^ (r >> np.uint64(XSHIFT))

    zero = np.zeros(rows, np.uint64)
    pool = [hashmix(entropy[:, i] if i < n_words else zero) for i in range(POOL_SIZE)]
    for src in range(POOL_SIZE):
        for dst in range(POOL_SIZE):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for src in range(POOL_SIZE, n_words):
        for dst in range(POOL_SIZE):
            pool[dst] = mix(pool[dst], hashmix(entropy[:, src]))
    hb = INIT_B
    out32 = []
    for i in range(2 * POOL_SIZE):
        v = pool[i % POOL_SIZE] ^ np.uint64(hb)
        hb = (hb * MULT_B) & MASK32
        v = (v * np.uint64(hb)) & np.uint64(MASK32)
        out32.append(v ^ (v >> np.uint64(XSHIFT)))
    lo, hi = np.stack(out32[0::2], 1), np.stack(out32[1::2], 1)
    return lo | (hi << np.uint64(32))


def pcg64_seeds(seed: int, link_hashes, window_indices, stream: int) -> list:
    """``[(state, inc)]``: the PCG64 state of ``default_rng([seed, h, k, stream])`` for each
    pair of ``link_hashes`` and ``window_indices`` (non-negative integers below 2**64;
    ValueError for a negative one, which numpy's cast would wrap)."""
    for name, values in (("link hash", link_hashes), ("window_index", window_indices)):
        raw = np.asarray(values)
        if raw.dtype.kind in "iO" and raw.size and bool((raw < 0).any()):
            raise ValueError(f"{name} must be >= 0, got {raw.min()}")
    h = np.asarray(link_hashes, dtype=np.uint64).reshape(-1)
    k = np.asarray(window_indices, dtype=np.uint64).reshape(-1)
    h, k = np.broadcast_arrays(h, k)
    head, tail = _words(seed), _words(stream)
    words = np.empty((len(h), 4), np.uint64)
    out = [None] * len(h)
    big_h, big_k = h > np.uint64(MASK32), k > np.uint64(MASK32)
    for wide_h in (False, True):          # a value of 2**32 or more takes two words
        for wide_k in (False, True):
            rows = np.flatnonzero((big_h == wide_h) & (big_k == wide_k))
            if not len(rows):
                continue
            cols = [np.full(len(rows), w, np.uint64) for w in head]
            for v, wide in ((h[rows], wide_h), (k[rows], wide_k)):
                cols.append(v & np.uint64(MASK32))
                if wide:
                    cols.append(v >> np.uint64(32))
            cols += [np.full(len(rows), w, np.uint64) for w in tail]
            words[rows] = _pool_state(np.stack(cols, 1))
    for i, (a, b, c, d) in enumerate(words.tolist()):
        inc = ((((c << 64) | d) << 1) | 1) & MASK128    # pcg64_set_seed: srandom(state, seq)
        state = (inc + ((a << 64) | b)) & MASK128
        out[i] = ((state * PCG_MULT + inc) & MASK128, inc)
    return out


class WindowGenerators:
    """One ``Generator`` set in turn to the state of each window (:meth:`at`): its draws are
    those of that window's own ``default_rng``. Use each before the next :meth:`at`."""

    def __init__(self):
        self.bit_generator = np.random.PCG64(0)
        self.generator = np.random.Generator(self.bit_generator)

    def at(self, state_inc) -> np.random.Generator:
        """The generator at ``(state, inc)`` from :func:`pcg64_seeds`."""
        state, inc = state_inc
        self.bit_generator.state = {"bit_generator": "PCG64",
                                    "state": {"state": state, "inc": inc},
                                    "has_uint32": 0, "uinteger": 0}
        return self.generator
