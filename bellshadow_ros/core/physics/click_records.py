"""The records of click level (:mod:`.clicks`, :mod:`.coincidence`) and their time convention.

Time tags are int64 picoseconds of detection time.  A photon emitted at ``t_e`` in a window
starting at ``t0`` is detected at ``t_e + d(t_e) + jitter`` with the one-way light time
``d(t_e) = light_time_s + light_time_rate * (t_e - t0)`` (``light_time_rate`` is dL/dt / c);
:func:`light_time_offset_ps` inverts this for the coincidence finder.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..units import PS_PER_S


class EndClicks(NamedTuple):
    """Clicks of one end: sorted int64 ``times_ps``, uint8 ``setting``, int8 ``outcome`` (+1/-1)."""
    times_ps: np.ndarray
    setting: np.ndarray
    outcome: np.ndarray


class _SimEnd(EndClicks):
    """:class:`EndClicks` made by :func:`.clicks.simulate_windows`: read-only arrays, settings
    below the ``n_settings`` :func:`sim_end` records (read it with :func:`simulated_n_settings`)."""


def sim_end(times_ps, setting, outcome, n_settings):
    """The clicks of one simulated end, made read-only and vouched for ``n_settings``."""
    for x in (times_ps, setting, outcome):
        x.flags.writeable = False
    e = _SimEnd(times_ps, setting, outcome)
    e.__dict__["n_settings"] = int(n_settings)
    return e


def simulated_n_settings(end) -> int | None:
    """The setting count the simulator vouches for in ``end`` (its clicks are valid for
    settings with at least that many, so the coincidence finder may skip its checks); None
    for any other end, one ``_replace``-d, or one whose arrays are writeable (a deep copy or
    a pickle): those are checked as usual."""
    if type(end) is not _SimEnd or any(x.flags.writeable for x in end):
        return None
    return end.__dict__.get("n_settings")


class LinkState(NamedTuple):
    """Link parameters of one window (constant over it, light time linear in time)."""
    eta_a: float
    eta_b: float
    light_time_a_s: float = 0.0
    light_time_b_s: float = 0.0
    light_time_rate_a: float = 0.0
    light_time_rate_b: float = 0.0
    noise_a_hz: float | None = None
    noise_b_hz: float | None = None
    visibility: float | None = None


class Window(NamedTuple):
    """One acquisition window (one run): the clicks of both ends and its link state."""
    t_start_s: float
    t_acq_s: float
    a: EndClicks
    b: EndClicks
    link: LinkState


def start_ps(t_start_s) -> int:
    """A window's start ``t_start_s`` in whole picoseconds (the origin of its time tags)."""
    return int(round(t_start_s * PS_PER_S))


def light_time_offset_ps(times_ps, t_start_s, light_time_s, light_time_rate=0.0):
    """Light-time offset (int64 ps) of each click, to subtract before pairing.

    Inverts ``t_d = t_e + light_time_s + light_time_rate (t_e - t0)``:
    ``offset = light_time_s + light_time_rate (t_e - t0)`` with
    ``t_e - t0 = (t_d - t0 - light_time_s) / (1 + light_time_rate)``.
    """
    t = np.asarray(times_ps)
    if light_time_rate == 0.0:
        return np.full(t.shape, int(round(light_time_s * PS_PER_S)), dtype=np.int64)
    return offsets_ps(t, start_ps(t_start_s), light_time_s * PS_PER_S, light_time_rate)


def offsets_ps(times_ps, t0_ps, light_time_ps, light_time_rate):
    """:func:`light_time_offset_ps` with its numbers in ps, each a scalar or one per click."""
    off = (times_ps - t0_ps).astype(float)   # lt + rate * rel / (1 + rate), rel = t - t0 - lt
    off -= light_time_ps
    off *= light_time_rate
    off /= 1.0 + light_time_rate
    off += light_time_ps
    np.rint(off, out=off)
    return off.astype(np.int64)
