"""Random 64-bit words from a ``numpy.random.Generator``: every bit fair and independent.

``Generator.bit_generator.random_raw`` is the cheapest source of random bits, but its words
carry 64 random bits only for 64-bit generators (PCG64, PCG64DXSM, Philox, SFC64); MT19937
gives 32 random bits per word.  :func:`random_words` joins two such words into one;
:func:`random_outcomes` turns them into uniform +1/-1 outcomes.
"""

from __future__ import annotations

import numpy as np


def random_words(rng: np.random.Generator, shape) -> np.ndarray:
    """uint64 array of ``shape`` whose bits are all independent fair coin flips."""
    bg = rng.bit_generator
    if isinstance(bg, np.random.MT19937):
        n = int(np.prod(shape))
        raw = bg.random_raw(2 * n)
        out = raw[0::2] << np.uint64(32)
        out |= raw[1::2]
        return out.reshape(shape)
    return bg.random_raw(shape)


def random_outcomes(rng, n):
    """Uniform +1/-1 as int8 (one random bit each)."""
    words = random_words(rng, (n + 63) // 64)
    bits = np.unpackbits(words.view(np.uint8))[:n].view(np.int8)
    bits *= -2
    bits += 1
    return bits
