"""Input checks shared by the physics functions: arrays, NaN and range, errors naming the input."""

from __future__ import annotations

import numpy as np


def check_nonneg(name, value):
    """Return ``value`` as a float array; ValueError naming it if NaN or < 0."""
    arr = np.asarray(value, dtype=float)
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN")
    if (arr < 0).any():
        raise ValueError(f"{name} must be >= 0")
    return arr


def check_probability(name, value):
    arr = check_nonneg(name, value)
    if (arr > 1).any():
        raise ValueError(f"{name} must be in [0, 1]")
    return arr
