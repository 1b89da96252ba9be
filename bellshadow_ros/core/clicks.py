"""Click level: time-tagged detector clicks of one link (physics contract §3, §7).

Pairs are emitted as a Poisson process of rate ``R`` (the singlet, or a
Werner mixture of visibility ``V0``); each photon of a pair gives a click at
its end with that end's transmittance, independently; noise clicks
(background + dark counts) are independent Poisson processes at each end.
Each click gets a setting drawn from that party's probabilities and an
outcome: uniform for noise and for a photon whose partner was lost, Born
rule (``P(same) = (1 + E_ij) / 2``, :func:`bell.true_pair_outcome_probabilities`)
for the B photon of a pair detected at both ends.

Only clicks are generated, never undetected pairs: by Poisson thinning the
clicks at A form one Poisson process of rate ``R eta_A + n_A`` whose
events are, independently, pairs also detected at B (prob. ``R eta_A
eta_B / S_A``), pairs lost at B, or noise; B adds an independent process of
rate ``R (1 - eta_A) eta_B + n_B``.  Sorted uniform times come from
normalised cumulative sums of exponentials (O(n), no sort).

Time tags are int64 picoseconds of detection time.  A photon emitted at
``t_e`` in a window starting at ``t0`` is detected at
``t_e + d(t_e) + jitter`` with the one-way light time
``d(t_e) = light_time_s + light_time_rate * (t_e - t0)`` (``light_time_rate``
is dL/dt / c).  Noise clicks are uniform in the window's detection
interval.  :func:`light_time_offset_ps` inverts this for the coincidence
finder.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np

from .bell import Settings, true_pair_outcome_probabilities
from .channel import _check_nonneg, _check_probability

PS_PER_S = 1_000_000_000_000


class EndClicks(NamedTuple):
    """Clicks of one end: sorted int64 ``times_ps``, uint8 ``setting``, int8 ``outcome`` (+1/-1)."""
    times_ps: np.ndarray
    setting: np.ndarray
    outcome: np.ndarray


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


def _sorted_uniform(rng, n, length):
    """``n`` sorted iid uniform points on [0, length) via exponential spacings."""
    if n == 0:
        return np.empty(0)
    c = np.cumsum(rng.standard_exponential(n + 1))
    out = c[:-1]
    out *= length / c[-1]
    return out


def _draw_settings(rng, n, probs):
    """Setting index per click (uint8) drawn with ``probs``."""
    cum = np.cumsum(probs)[:-1]
    if cum.size == 0:
        return np.zeros(n, dtype=np.uint8)
    u = rng.random(n)
    out = (u >= cum[0]).view(np.uint8)
    for c in cum[1:]:
        out = out + (u >= c).view(np.uint8)
    return out.astype(np.uint8, copy=False)


def _random_outcomes(rng, n):
    """Uniform +1/-1 as int8 (one random bit each)."""
    words = rng.bit_generator.random_raw((n + 63) // 64)
    bits = np.unpackbits(words.view(np.uint8))[:n].view(np.int8)
    bits *= -2
    bits += 1
    return bits


def _times_ps(t0_ps, light_time_s, t_rel_s, rate, jitter_s, rng):
    """Detection times (int64 ps): ``t0 + light_time + t_rel (1 + rate) [+ jitter]``."""
    x = t_rel_s * ((1.0 + rate) * PS_PER_S)
    x += light_time_s * PS_PER_S
    if jitter_s > 0:
        x += rng.normal(0.0, jitter_s * PS_PER_S, x.size)
    np.rint(x, out=x)
    out = x.astype(np.int64)
    out += t0_ps
    return out


def simulate_window(rng, eta_a, eta_b, t_acq_s, settings=None, source_rate_hz=1e7,
                    noise_a_hz=0.0, noise_b_hz=0.0, t_start_s=0.0,
                    light_time_a_s=0.0, light_time_b_s=0.0,
                    light_time_rate_a=0.0, light_time_rate_b=0.0,
                    jitter_a_s=0.0, jitter_b_s=0.0, visibility=1.0, rotation_rad=0.0):
    """Clicks of both ends for pairs emitted in ``[t_start_s, t_start_s + t_acq_s)``.

    Scalars only (one link, one window).  Returns a :class:`Window`.  Every
    draw comes from ``rng`` (a ``numpy.random.Generator``).
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    settings = Settings.chsh() if settings is None else settings
    ea = float(_check_probability("eta_a", eta_a))
    eb = float(_check_probability("eta_b", eta_b))
    t_acq = float(_check_nonneg("t_acq_s", t_acq_s))
    r = float(_check_nonneg("source_rate_hz", source_rate_hz))
    na = float(_check_nonneg("noise_a_hz", noise_a_hz))
    nb = float(_check_nonneg("noise_b_hz", noise_b_hz))
    ja = float(_check_nonneg("jitter_a_s", jitter_a_s))
    jb = float(_check_nonneg("jitter_b_s", jitter_b_s))
    lta = float(_check_nonneg("light_time_a_s", light_time_a_s))
    ltb = float(_check_nonneg("light_time_b_s", light_time_b_s))
    v0 = float(_check_probability("visibility", visibility))
    ra, rb = float(light_time_rate_a), float(light_time_rate_b)
    for name, x in (("light_time_rate_a", ra), ("light_time_rate_b", rb), ("t_start_s", t_start_s),
                    ("rotation_rad", rotation_rad)):
        if not np.isfinite(x):
            raise ValueError(f"{name} must be finite")
    if abs(ra) >= 1 or abs(rb) >= 1:
        raise ValueError("light_time_rate_a/b must be in (-1, 1)")

    # --- end A: one Poisson process of all its clicks (emission-time frame) ---
    # noise rate in the emission frame is n (1 + rate) so that it is n in detection time
    rate_both = r * ea * eb
    rate_a_only = r * ea * (1.0 - eb)
    rate_noise_a = na * (1.0 + ra)
    total_a = rate_both + rate_a_only + rate_noise_a
    n_a = int(rng.poisson(total_a * t_acq))
    t_a = _sorted_uniform(rng, n_a, t_acq)
    u = rng.random(n_a)
    both = u < (rate_both / total_a if total_a > 0 else 0.0)
    set_a = _draw_settings(rng, n_a, settings.probs_a)
    out_a = _random_outcomes(rng, n_a)

    # --- end B: partners of the "both" pairs + an independent process ---
    rate_b_extra = r * (1.0 - ea) * eb + nb * (1.0 + rb)
    n_x = int(rng.poisson(rate_b_extra * t_acq))
    t_x = _sorted_uniform(rng, n_x, t_acq)
    t_p = t_a[both]
    n_p = t_p.size
    # merge two sorted arrays: positions of the extra clicks in the union
    pos_x = np.searchsorted(t_p, t_x, side="left") + np.arange(n_x)
    is_x = np.zeros(n_p + n_x, dtype=bool)
    is_x[pos_x] = True
    t_b = np.empty(n_p + n_x)
    t_b[pos_x] = t_x
    t_b[~is_x] = t_p
    set_b = _draw_settings(rng, n_p + n_x, settings.probs_b)
    out_b = np.empty(n_p + n_x, dtype=np.int8)
    out_b[pos_x] = _random_outcomes(rng, n_x)
    # Born rule for the partners, conditioned on A's (uniform) outcome
    p = true_pair_outcome_probabilities(settings, v0, rotation_rad)
    p_same = p[..., 0, 0] + p[..., 1, 1]
    sb_p = set_b[~is_x]
    same = rng.random(n_p) < p_same[set_a[both], sb_p]
    oa_p = out_a[both]
    out_b[~is_x] = np.where(same, oa_p, -oa_p)

    # --- detection times in ps ---
    t0_ps = int(round(t_start_s * PS_PER_S))
    times_a = _times_ps(t0_ps, lta, t_a, ra, ja, rng)
    times_b = _times_ps(t0_ps, ltb, t_b, rb, jb, rng)
    end_a = _sort_end(times_a, set_a, out_a) if ja > 0 else EndClicks(times_a, set_a, out_a)
    end_b = _sort_end(times_b, set_b, out_b) if jb > 0 else EndClicks(times_b, set_b, out_b)
    link = LinkState(ea, eb, lta, ltb, ra, rb, na, nb, v0)
    return Window(float(t_start_s), t_acq, end_a, end_b, link)


def _sort_end(times, setting, outcome):
    if times.size > 1 and (np.diff(times) < 0).any():  # only with jitter
        order = np.argsort(times, kind="stable")
        times, setting, outcome = times[order], setting[order], outcome[order]
    return EndClicks(times, setting, outcome)


def light_time_offset_ps(times_ps, t_start_s, light_time_s, light_time_rate=0.0):
    """Light-time offset (int64 ps) of each click, to subtract before pairing.

    Inverts ``t_d = t_e + light_time_s + light_time_rate (t_e - t0)``:
    ``offset = light_time_s + light_time_rate (t_e - t0)`` with
    ``t_e - t0 = (t_d - t0 - light_time_s) / (1 + light_time_rate)``.
    """
    t = np.asarray(times_ps)
    t0_ps = int(round(t_start_s * PS_PER_S))
    lt_ps = light_time_s * PS_PER_S
    if light_time_rate == 0.0:
        return np.full(t.shape, int(round(lt_ps)), dtype=np.int64)
    rel = (t - t0_ps).astype(float) - lt_ps
    off = lt_ps + light_time_rate * rel / (1.0 + light_time_rate)
    return np.rint(off).astype(np.int64)


def stream_windows(rng, link, t_acq_s, settings=None, source_rate_hz=1e7,
                   noise_a_hz=0.0, noise_b_hz=0.0, n_windows=None, t_start_s=0.0,
                   jitter_a_s=0.0, jitter_b_s=0.0, visibility=1.0, rotation_rad=0.0):
    """Yield successive :class:`Window` s of a pass, one at a time.

    ``link`` is either a callable ``link(t_s) -> LinkState`` evaluated at
    each window start ``t_start_s + k t_acq_s`` for ``k < n_windows``
    (``n_windows`` required), or an iterable of :class:`LinkState` (one per
    window; ``n_windows`` optionally truncates).  A ``LinkState``'s
    ``noise_*_hz`` / ``visibility``, when not None, override the defaults
    given here.  Only one window's clicks exist at a time: memory does not
    grow with the pass length.
    """
    if callable(link):
        if n_windows is None:
            raise ValueError("n_windows is required when link is a callable of time")
        states: Iterable = (link(t_start_s + k * t_acq_s) for k in range(int(n_windows)))
    else:
        states = link
    for k, st in enumerate(states):
        if n_windows is not None and k >= n_windows:
            break
        st = LinkState(*st) if not isinstance(st, LinkState) else st
        yield simulate_window(
            rng, st.eta_a, st.eta_b, t_acq_s, settings, source_rate_hz,
            noise_a_hz if st.noise_a_hz is None else st.noise_a_hz,
            noise_b_hz if st.noise_b_hz is None else st.noise_b_hz,
            t_start_s + k * t_acq_s, st.light_time_a_s, st.light_time_b_s,
            st.light_time_rate_a, st.light_time_rate_b, jitter_a_s, jitter_b_s,
            visibility if st.visibility is None else st.visibility, rotation_rad)
