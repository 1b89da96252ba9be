"""Colours and scales shared by the log functions."""

from __future__ import annotations

import math

import numpy as np

#: 3D scene unit: kilometres (ECEF metres times this).
SCENE_PER_M = 1e-3

#: Link colours by the live verdict of the link's latest Bell test, RGBA.
PASS = (40, 200, 80, 255)
FAIL = (220, 50, 40, 255)
NO_TEST = (150, 150, 150, 200)

SATELLITE = (255, 210, 60, 255)
STATION = (80, 200, 255, 255)
CITY = (235, 235, 235, 255)
GLOBE = (22, 46, 92, 255)
GRATICULE = (90, 120, 170, 255)
#: Coastlines and country borders (Natural Earth 1:110m) on the globe and the map.
COASTLINE = (200, 215, 235, 255)
BORDER = (140, 150, 170, 200)
EQUATOR = (150, 180, 230, 255)
OUTLINE = (255, 255, 255, 255)      # on the globe
OUTLINE_MAP = (30, 30, 60, 255)      # on the (light) map

#: Shadow cells, all opaque (Rerun draws translucent points nearly black): visible but outside
#: the shadow (light slate), and without a defined S, e.g. not sampled (dark slate).
CELL_OUTSIDE = (150, 155, 175, 255)
CELL_UNDEFINED = (90, 95, 115, 255)
#: Inside the shadow: a ramp from S = 2 (amber) to S = 2 sqrt 2 (green).
CELL_RAMP_LO = np.array([250, 180, 30], float)
CELL_RAMP_HI = np.array([30, 220, 90], float)
CELL_ALPHA_IN = 255
S_LOCAL = 2.0
S_TSIRELSON = 2.0 * math.sqrt(2.0)


def verdict_color(passed: bool | None) -> tuple:
    """Colour of a link: ``True`` pass, ``False`` fail, ``None`` no test yet."""
    return NO_TEST if passed is None else (PASS if passed else FAIL)


def shadow_cell_colors(s_mean, in_shadow) -> np.ndarray:
    """RGBA (n, 4) uint8 per shadow cell.

    In the shadow: the ramp by S from 2 (amber) to 2 sqrt 2 (green); visible outside it:
    light slate; S undefined (NaN) outside the shadow: dark slate.
    """
    s = np.asarray(s_mean, float)
    inside = np.asarray(in_shadow, bool)
    out = np.empty((s.size, 4), np.uint8)
    out[:] = CELL_OUTSIDE
    out[~np.isfinite(s) & ~inside] = CELL_UNDEFINED
    f = np.clip((np.nan_to_num(s, nan=S_LOCAL) - S_LOCAL) / (S_TSIRELSON - S_LOCAL), 0.0, 1.0)
    rgb = CELL_RAMP_LO + f[:, None] * (CELL_RAMP_HI - CELL_RAMP_LO)
    out[inside, :3] = np.round(rgb[inside]).astype(np.uint8)
    out[inside, 3] = CELL_ALPHA_IN
    return out


#: Pass-probability colour map: stops of viridis at P = 0, 0.25, 0.5, 0.75, 1 (RGB).
PROBABILITY_STOPS = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98],
                              [253, 231, 37]], float)
#: Alpha of a cell of pass probability 0 (faint) and 1 (opaque).
PROBABILITY_ALPHA = (60, 255)


def probability_colors(pass_probability) -> np.ndarray:
    """RGBA (n, 4) uint8 per cell from its pass probability: viridis from 0 (violet, faint) to
    1 (yellow, opaque); NaN as 0."""
    q = np.clip(np.nan_to_num(np.asarray(pass_probability, float), nan=0.0), 0.0, 1.0)
    x = np.linspace(0.0, 1.0, PROBABILITY_STOPS.shape[0])
    out = np.empty((q.size, 4), np.uint8)
    for k in range(3):
        out[:, k] = np.round(np.interp(q, x, PROBABILITY_STOPS[:, k])).astype(np.uint8)
    lo, hi = PROBABILITY_ALPHA
    out[:, 3] = np.round(lo + q * (hi - lo)).astype(np.uint8)
    return out


def series_color(key: str) -> tuple:
    """A stable, distinct-enough colour for a series name (same name, same colour)."""
    h = (sum((i + 1) * ord(c) for i, c in enumerate(key)) * 0.6180339887) % 1.0
    # HSV with s = 0.7, v = 0.95 to RGB
    i = int(h * 6)
    f = h * 6 - i
    v, s = 0.95, 0.7
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    r, g, b = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i % 6]
    return (int(r * 255), int(g * 255), int(b * 255), 255)
