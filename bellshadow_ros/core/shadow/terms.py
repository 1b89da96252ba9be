"""The CHSH terms of a setting choice: each setting pair's share of the coincidences and its
unit-visibility correlator. A leaf of ``shadow/``: :mod:`.params` checks a tabulated engine's
settings with it, :mod:`.tabulated` builds its pass law on it.
"""

from __future__ import annotations

import numpy as np

from ..physics.bell import correlation


def pair_terms(settings, pairs):
    """``(w, e)`` of setting pairs ``[(i, j), ...]``: each pair's share of the coincidences
    (``p_a p_b``) and its unit-visibility correlator."""
    e = correlation(settings, 1.0)
    pa, pb = np.asarray(settings.probs_a), np.asarray(settings.probs_b)
    return (np.array([pa[i] * pb[j] for i, j in pairs]),
            np.array([e[i, j] for i, j in pairs]))


def chsh_terms(settings) -> tuple[float, float]:
    """``(w, e)``: the share of coincidences each CHSH setting pair gets (``p_a p_b``) and
    each term's unit-visibility correlator signed as it enters S; ``ValueError`` when the four
    terms differ (non-uniform setting choice, other angles): their law then needs all four."""
    (a1, a2), (b1, b2) = settings.chsh_a, settings.chsh_b
    w, e = pair_terms(settings, ((a1, b1), (a1, b2), (a2, b1), (a2, b2)))
    ee = settings.chsh_sign * np.array([1.0, 1.0, -1.0, 1.0]) * e
    if np.ptp(w) > 1e-12 or np.ptp(ee) > 1e-12:
        raise ValueError("the tabulated pass probability needs four alike CHSH terms (uniform "
                         f"setting choice, ideal angles); got shares {w.round(6).tolist()} and "
                         f"correlators {ee.round(6).tolist()}")
    return float(w[0]), float(ee[0])
