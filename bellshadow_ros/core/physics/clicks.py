"""Click level: time-tagged detector clicks of one link (docs/physics.md §3, §7).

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
normalised cumulative sums of exponentials (O(n), no sort; each ``-log(1 - U)``).
The A clicks whose pair is also detected at B are picked by geometric gaps
between Bernoulli successes; settings with dyadic probabilities (e.g. uniform
over 2 or 4 settings) and the uniform outcome come from one random byte per
click, other probabilities from a uniform per click.

Time tags are int64 picoseconds of detection time.  A photon emitted at
``t_e`` in a window starting at ``t0`` is detected at
``t_e + d(t_e) + jitter`` with the one-way light time
``d(t_e) = light_time_s + light_time_rate * (t_e - t0)`` (``light_time_rate``
is dL/dt / c).  Noise clicks are uniform in the window's detection
interval.  :func:`light_time_offset_ps` inverts this for the coincidence
finder.

:func:`simulate_windows` simulates several windows at once (one generator per window), each
exactly as :func:`simulate_window` would: the per-window cost of many small array calls is
paid once per batch.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ..units import PS_PER_S
from .bell import Settings, true_pair_outcome_probabilities
from .randbits import random_outcomes, random_words
from .scratch import scratch


class EndClicks(NamedTuple):
    """Clicks of one end: sorted int64 ``times_ps``, uint8 ``setting``, int8 ``outcome`` (+1/-1)."""
    times_ps: np.ndarray
    setting: np.ndarray
    outcome: np.ndarray


class _SimEnd(EndClicks):
    """:class:`EndClicks` made by :func:`simulate_window`: read-only arrays, settings below
    the ``n_settings`` :func:`_sim_end` records (read it with :func:`simulated_n_settings`)."""


def _sim_end(times, setting, outcome, n_settings):
    for x in (times, setting, outcome):
        x.flags.writeable = False
    e = _SimEnd(times, setting, outcome)
    e.__dict__["n_settings"] = int(n_settings)
    return e


def simulated_n_settings(end) -> int | None:
    """The setting count :func:`simulate_window` vouches for in ``end`` (its clicks are valid
    for settings with at least that many, so the coincidence finder may skip its checks);
    None for any other end, one ``_replace``-d, or one whose arrays are writeable (a deep copy
    or a pickle): those are checked as usual."""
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


def _check_scalar(name, x, hi=None):
    """``x`` as a float; ValueError naming it if NaN, < 0 (or > ``hi``)."""
    v = float(x)
    if v != v:
        raise ValueError(f"{name} contains NaN")
    if v < 0:
        raise ValueError(f"{name} must be >= 0")
    if hi is not None and v > hi:
        raise ValueError(f"{name} must be in [0, 1]")
    return v


def _neg_log_cumsum(rng, m):
    """Partial sums ``S_1 .. S_m`` of iid standard exponentials, *negated* (float64, decreasing).

    Each exponential is ``-log(1 - U)`` with ``U = rng.random()`` (inverse CDF; about twice
    as fast as ``standard_exponential`` here); the sign is left to the caller's scale factor.
    """
    u = rng.random(m)
    np.subtract(1.0, u, out=u)
    np.log(u, out=u)
    np.cumsum(u, out=u)
    return u


def _sorted_uniform(rng, n, length):
    """``n`` sorted iid uniform points on [0, length) via exponential spacings."""
    if n == 0:
        return np.empty(0)
    c = _neg_log_cumsum(rng, n + 1)
    out = c[:-1]
    out *= length / c[-1]
    return out


_ROUND_MAGIC = 1.5 * 2.0 ** 52          # x + this, for |x| < 2**51, rounds x to an integer
_ROUND_MAGIC_BITS = int(np.float64(_ROUND_MAGIC).view(np.int64))


def _finish_ps(x, t0_ps, light_time_s, jitter_s, rng):
    """``x`` (float ps since emission at t0; overwritten) + light time [+ jitter], rounded to
    the nearest ps (ties to even, as ``np.rint``), + ``t0_ps``: int64.

    Converts in place when ``|x| < 2**50`` (adding 1.5 * 2**52 rounds to an integer whose
    bits are those of the constant plus the integer): the result is a view of ``x``'s buffer,
    no new array.  ``x`` without jitter is sorted, so its ends bound it.
    """
    if light_time_s:
        x += light_time_s * PS_PER_S
    if jitter_s > 0:
        z = rng.standard_normal(x.size)
        z *= jitter_s * PS_PER_S
        x += z
        small = x.size == 0 or np.abs(x).max() < 2.0 ** 50
    else:
        small = x.size == 0 or (x[-1] < 2.0 ** 50 and x[0] > -2.0 ** 50)
    if small:
        x += _ROUND_MAGIC
        out = x.view(np.int64)
        out -= _ROUND_MAGIC_BITS
    else:
        np.rint(x, out=x)
        out = x.astype(np.int64)
    if t0_ps:
        out += t0_ps
    return out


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
            elif lut is not None:
                lut.setflags(write=False)
            return bits, lut, cum
    return None, None, cum


def _settings_outcomes(rng, n, probs, with_outcomes=True):
    """Settings (uint8, drawn with ``probs``) and uniform outcomes +1/-1 (int8) of ``n`` clicks.

    With dyadic probabilities both come from one random byte per click (low bits: setting,
    top bit: outcome); otherwise the setting from a uniform and the outcome from a bit.
    """
    bits, lut, cum = _setting_sampler(probs if type(probs) is tuple else tuple(probs))
    if bits is None:
        u = rng.random(n)
        s = (u >= cum[0]).astype(np.uint8)
        for c in cum[1:]:
            s += u >= c
        return s, (random_outcomes(rng, n) if with_outcomes else None)
    if bits == 0 and not with_outcomes:
        return np.zeros(n, dtype=np.uint8), None
    raw = random_words(rng, (n + 7) // 8).view(np.uint8)[:n]
    if bits == 0:
        s = np.zeros(n, dtype=np.uint8)
    else:
        s = raw & np.uint8((1 << bits) - 1)
        if lut is not None:
            s = lut[s]
    if not with_outcomes:
        return s, None
    o = raw.view(np.int8) >> np.int8(7)    # top bit: 0 or -1 (arithmetic shift)
    o |= np.int8(1)                         # -> +1 or -1
    return s, o


_ARANGE1 = np.arange(1, 1, dtype=np.int64)


def _arange1(m):
    """``1 .. m`` (int64, read-only; a view of a cached array)."""
    global _ARANGE1
    if _ARANGE1.size < m:
        a = np.arange(1, max(m, 2 * _ARANGE1.size) + 1, dtype=np.int64)
        a.setflags(write=False)
        _ARANGE1 = a
    return _ARANGE1[:m]


def _bernoulli_positions(rng, n, p):
    """Sorted indices ``i < n`` of the successes of ``n`` iid Bernoulli(``p``) trials.

    Drawn as geometric gaps between successes (cost ~ ``n p`` draws, not ``n``).
    """
    if n == 0 or p <= 0.0:
        return np.empty(0, dtype=np.int64)
    if p >= 1.0:
        return np.arange(n, dtype=np.int64)
    mean = n * p
    m = int(mean + 6.0 * math.sqrt(mean) + 16)

    inv_log_q = 1.0 / math.log1p(-p)
    steps = _arange1(m)

    def gaps():
        # geometric by inversion, 1 + floor(E / -log(1 - p)) with E = -log(1 - U)
        # (P(gap > k) = (1 - p)**k; numpy's geometric does the same per element in C).  A
        # gap beyond n ends the successes within n: clipping it changes nothing below n and
        # keeps the partial sums far from int64 overflow when p is tiny
        g = rng.random(m)
        np.subtract(1.0, g, out=g)
        np.log(g, out=g)
        g *= inv_log_q
        np.minimum(g, n, out=g)
        g = g.astype(np.int64)
        np.cumsum(g, out=g)
        g += steps
        return g

    pos = gaps()
    while pos[-1] < n:  # rare: draw on until past the last trial
        more = gaps()
        more += pos[-1]
        pos = np.concatenate((pos, more))
    pos = pos[:np.searchsorted(pos, n, side="right")]
    pos -= 1
    return pos


@lru_cache(maxsize=64)
def _p_same(settings, visibility, rotation_rad):
    """Born-rule ``P(same outcome | i, j)`` of a true pair, shape (nA, nB) (read-only)."""
    p = true_pair_outcome_probabilities(settings, visibility, rotation_rad)
    p_same = np.ascontiguousarray(p[..., 0, 0] + p[..., 1, 1])
    p_same.setflags(write=False)
    return p_same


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
    ea = _check_scalar("eta_a", eta_a, 1.0)
    eb = _check_scalar("eta_b", eta_b, 1.0)
    t_acq = _check_scalar("t_acq_s", t_acq_s)
    r = _check_scalar("source_rate_hz", source_rate_hz)
    na = _check_scalar("noise_a_hz", noise_a_hz)
    nb = _check_scalar("noise_b_hz", noise_b_hz)
    ja = _check_scalar("jitter_a_s", jitter_a_s)
    jb = _check_scalar("jitter_b_s", jitter_b_s)
    lta = _check_scalar("light_time_a_s", light_time_a_s)
    ltb = _check_scalar("light_time_b_s", light_time_b_s)
    v0 = _check_scalar("visibility", visibility, 1.0)
    ra, rb = float(light_time_rate_a), float(light_time_rate_b)
    t_start, rot = float(t_start_s), float(rotation_rad)
    for name, x in (("light_time_rate_a", ra), ("light_time_rate_b", rb), ("t_start_s", t_start),
                    ("rotation_rad", rot)):
        if not math.isfinite(x):
            raise ValueError(f"{name} must be finite")
    if abs(ra) >= 1 or abs(rb) >= 1:
        raise ValueError("light_time_rate_a/b must be in (-1, 1)")
    t0_ps = int(round(t_start_s * PS_PER_S))

    # --- end A: one Poisson process of all its clicks (emission-time frame) ---
    # noise rate in the emission frame is n (1 + rate) so that it is n in detection time
    rate_both = r * ea * eb
    rate_a_only = r * ea * (1.0 - eb)
    rate_noise_a = na * (1.0 + ra)
    total_a = rate_both + rate_a_only + rate_noise_a
    n_a = int(rng.poisson(total_a * t_acq))
    # sorted uniform emission times = normalised partial sums of n_a + 1 exponentials
    c = _neg_log_cumsum(rng, n_a + 1) if n_a else None
    # clicks whose pair is also detected at B: iid with probability rate_both / total_a
    both = _bernoulli_positions(rng, n_a, rate_both / total_a if total_a > 0 else 0.0)
    set_a, out_a = _settings_outcomes(rng, n_a, settings.probs_a)
    if n_a:
        t_p = c[both]
        t_p *= t_acq / c[-1]                     # emission times (s) of the pairs seen at B
        x = c[:-1]
        x *= (1.0 + ra) * PS_PER_S * t_acq / c[-1]
        times_a = _finish_ps(x, t0_ps, lta, ja, rng)
    else:
        t_p, times_a = np.empty(0), np.empty(0, dtype=np.int64)

    # --- end B: partners of the "both" pairs + an independent process ---
    rate_b_extra = r * (1.0 - ea) * eb + nb * (1.0 + rb)
    n_x = int(rng.poisson(rate_b_extra * t_acq))
    t_x = _sorted_uniform(rng, n_x, t_acq)
    n_p = t_p.size
    if n_x == 0:
        t_b, partner = t_p, None
    else:
        # merge two sorted arrays: positions of the extra clicks in the union
        pos_x = np.searchsorted(t_p, t_x, side="left")
        pos_x += np.arange(n_x)
        partner = np.ones(n_p + n_x, dtype=bool)
        partner[pos_x] = False
        t_b = np.empty(n_p + n_x)
        t_b[pos_x] = t_x
        t_b[partner] = t_p
    # settings of all B clicks; outcomes uniform (noise, partner lost), replaced below for partners
    set_b, out_b = _settings_outcomes(rng, n_p + n_x, settings.probs_b)
    if n_p:
        # Born rule for the partners, conditioned on A's (uniform) outcome
        p_same = _p_same(settings, v0, rot)
        sb_p = set_b if partner is None else set_b[partner]
        same = rng.random(n_p) < p_same[set_a[both], sb_p]
        oa_p = out_a[both]
        ob_p = np.where(same, oa_p, -oa_p)
        if partner is None:
            out_b = ob_p
        else:
            out_b[partner] = ob_p

    # --- detection times in ps ---
    times_b = _finish_ps(t_b * ((1.0 + rb) * PS_PER_S), t0_ps, ltb, jb, rng)
    end_a = _sort_end(times_a, set_a, out_a) if ja > 0 else (times_a, set_a, out_a)
    end_b = _sort_end(times_b, set_b, out_b) if jb > 0 else (times_b, set_b, out_b)
    end_a = _sim_end(*end_a, settings.n_a)
    end_b = _sim_end(*end_b, settings.n_b)
    link = LinkState(ea, eb, lta, ltb, ra, rb, na, nb, v0)
    return Window(t_start, t_acq, end_a, end_b, link)


def _sort_end(times, setting, outcome):
    if times.size > 1 and (times[1:] < times[:-1]).any():  # only with jitter
        order = np.argsort(times, kind="stable")
        times, setting, outcome = times[order], setting[order], outcome[order]
    return times, setting, outcome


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
    off = (t - t0_ps).astype(float)   # lt_ps + rate * rel / (1 + rate), rel = t - t0 - lt_ps
    off -= lt_ps
    off *= light_time_rate
    off /= 1.0 + light_time_rate
    off += lt_ps
    np.rint(off, out=off)
    return off.astype(np.int64)


def _segment_ids(lengths):
    """Segment index of every element of consecutive segments of ``lengths``: intp."""
    return np.repeat(np.arange(lengths.size), lengths)


def _dyadic_bytes(raw, probs):
    """Settings (uint8) and uniform outcomes +1/-1 (int8) from one random byte per click, as
    :func:`_settings_outcomes` makes them (dyadic ``probs`` only)."""
    bits, lut, _ = _setting_sampler(probs if type(probs) is tuple else tuple(probs))
    if bits == 0:
        s = np.zeros(raw.size, dtype=np.uint8)
    else:
        s = raw & np.uint8((1 << bits) - 1)
        if lut is not None:
            s = lut[s]
    o = raw.view(np.int8) >> np.int8(7)
    o |= np.int8(1)
    return s, o


def simulate_windows(rngs, links, t_acq_s, settings=None, source_rate_hz=1e7, noise_a_hz=0.0,
                     noise_b_hz=0.0, t_starts_s=None, jitter_a_s=0.0, jitter_b_s=0.0,
                     visibility=1.0, rotation_rad=0.0):
    """:func:`simulate_window` for several windows at once: a list of :class:`Window`.

    Window ``k`` is exactly ``simulate_window(rngs[k], ...)`` for ``links[k]`` (a
    :class:`LinkState`; its ``noise_*_hz`` / ``visibility``, when not None, override the
    defaults given here, as in :func:`.streams.stream_windows`) starting at ``t_starts_s[k]``
    (default ``k t_acq_s``): same draws from each window's own generator, same clicks.  The
    windows' arithmetic is done on all of them together, so a window costs much less than a
    call of :func:`simulate_window` (with jitter, or settings probabilities that are not
    dyadic, the windows are simulated one by one).  The windows' arrays are views of arrays
    shared by the batch.
    """
    settings = Settings.chsh() if settings is None else settings
    n_w = len(links)
    if t_starts_s is None:
        t_starts_s = [k * float(t_acq_s) for k in range(n_w)]
    if len(rngs) != n_w or len(t_starts_s) != n_w:
        raise ValueError("rngs, links and t_starts_s must have one entry per window")
    links = [st if isinstance(st, LinkState) else LinkState(*st) for st in links]
    args = [(st.eta_a, st.eta_b, t_acq_s, settings, source_rate_hz,
             noise_a_hz if st.noise_a_hz is None else st.noise_a_hz,
             noise_b_hz if st.noise_b_hz is None else st.noise_b_hz, t0, st.light_time_a_s,
             st.light_time_b_s, st.light_time_rate_a, st.light_time_rate_b, jitter_a_s,
             jitter_b_s, visibility if st.visibility is None else st.visibility, rotation_rad)
            for st, t0 in zip(links, t_starts_s)]
    dyadic = (_setting_sampler(tuple(settings.probs_a))[0] is not None
              and _setting_sampler(tuple(settings.probs_b))[0] is not None)
    if (not n_w or float(jitter_a_s) or float(jitter_b_s) or not dyadic
            or any(not isinstance(g, np.random.Generator) for g in rngs)):
        return [simulate_window(g, *a) for g, a in zip(rngs, args)]
    rot = float(rotation_rad)
    if not math.isfinite(rot):
        raise ValueError("rotation_rad must be finite")

    # --- per window: the scalars of simulate_window and the draws of end A ---
    par = []
    n_a = np.empty(n_w, dtype=np.int64)
    for k, (g, a) in enumerate(zip(rngs, args)):
        ea = _check_scalar("eta_a", a[0], 1.0)
        eb = _check_scalar("eta_b", a[1], 1.0)
        t_acq = _check_scalar("t_acq_s", a[2])
        r = _check_scalar("source_rate_hz", a[4])
        na = _check_scalar("noise_a_hz", a[5])
        nb = _check_scalar("noise_b_hz", a[6])
        lta = _check_scalar("light_time_a_s", a[8])
        ltb = _check_scalar("light_time_b_s", a[9])
        v0 = _check_scalar("visibility", a[14], 1.0)
        ra, rb, t_start = float(a[10]), float(a[11]), float(a[7])
        for name, x in (("light_time_rate_a", ra), ("light_time_rate_b", rb),
                        ("t_start_s", t_start)):
            if not math.isfinite(x):
                raise ValueError(f"{name} must be finite")
        if abs(ra) >= 1 or abs(rb) >= 1:
            raise ValueError("light_time_rate_a/b must be in (-1, 1)")
        rate_both = r * ea * eb
        total_a = rate_both + r * ea * (1.0 - eb) + na * (1.0 + ra)
        n_a[k] = int(g.poisson(total_a * t_acq))
        par.append((ea, eb, t_acq, r, na, nb, lta, ltb, v0, ra, rb, t_start,
                    int(round(a[7] * PS_PER_S)), rate_both / total_a if total_a > 0 else 0.0,
                    r * (1.0 - ea) * eb + nb * (1.0 + rb)))
    t_acq_w = np.array([p[2] for p in par])
    p_both = np.array([p[13] for p in par])
    live = n_a > 0
    len_c = np.where(live, n_a + 1, 0)
    end_c = np.cumsum(len_c)
    start_c = end_c - len_c
    # geometric gaps (see _bernoulli_positions) where 0 < p < 1
    gapped = live & (p_both > 0.0) & (p_both < 1.0)
    len_g = np.zeros(n_w, dtype=np.int64)
    for k in np.flatnonzero(gapped):  # the same m as _bernoulli_positions, in Python floats
        mean = int(n_a[k]) * par[k][13]
        len_g[k] = int(mean + 6.0 * math.sqrt(mean) + 16)
    end_g = np.cumsum(len_g)
    start_g = end_g - len_g
    u = scratch(("batch", "u"), int(end_c[-1]), float)
    u = np.empty(int(end_c[-1])) if u is None else u
    gap = scratch(("batch", "gap"), int(end_g[-1]), float)
    gap = np.empty(int(end_g[-1])) if gap is None else gap
    for k, g in enumerate(rngs):
        if len_c[k]:
            g.random(out=u[start_c[k]:end_c[k]])
            if len_g[k]:
                g.random(out=gap[start_g[k]:end_g[k]])
    np.subtract(1.0, u, out=u)
    np.log(u, out=u)
    # per window, on its own (the same rounding as simulate_window): partial sums, end A's
    # detection times in ps (_finish_ps without jitter)
    end_a = np.cumsum(n_a)
    x = np.empty(int(end_a[-1]))
    times_a = x.view(np.int64)
    c_last = np.zeros(n_w)
    for k in np.flatnonzero(live):
        seg = u[start_c[k]:end_c[k]]
        seg.cumsum(out=seg)
        c_last[k] = cl = seg[-1]
        p = par[k]
        xs = x[end_a[k] - n_a[k]:end_a[k]]
        np.multiply(seg[:-1], (1.0 + p[9]) * PS_PER_S * p[2] / cl, out=xs)
        if p[6]:
            xs += p[6] * PS_PER_S
        if xs[-1] < 2.0 ** 50 and xs[0] > -2.0 ** 50:
            xs += _ROUND_MAGIC
            xs.view(np.int64)[:] -= _ROUND_MAGIC_BITS - p[12]
        else:
            np.rint(xs, out=xs)
            times_a[end_a[k] - n_a[k]:end_a[k]] = xs.astype(np.int64) + p[12]
    # successes of the Bernoulli trials: positions (1-based) below n, per window
    pos_lists = [None] * n_w
    if gap.size:
        gw = _segment_ids(len_g)
        np.subtract(1.0, gap, out=gap)
        np.log(gap, out=gap)
        inv_log_q = np.zeros(n_w)
        for k in np.flatnonzero(gapped):
            inv_log_q[k] = 1.0 / math.log1p(-par[k][13])
        gap *= inv_log_q[gw]
        np.minimum(gap, n_a[gw].astype(float), out=gap)
        gi = gap.astype(np.int64)
        gi.cumsum(out=gi)
        before = np.concatenate(([0], gi[end_g[:-1] - 1]))
        gi -= np.repeat(np.where(len_g > 0, before, 0), len_g)  # integer: exact per window
        gi += np.arange(1, gi.size + 1) - np.repeat(start_g, len_g)
        short = np.flatnonzero(gapped & (gi[np.maximum(end_g - 1, 0)] < n_a))
        for k in short:  # rare: draw on until past the last trial, as _bernoulli_positions
            pos = gi[start_g[k]:end_g[k]].copy()
            n, m, g = int(n_a[k]), int(len_g[k]), rngs[k]
            steps = _arange1(m)
            while pos[-1] < n:
                more = g.random(m)
                np.subtract(1.0, more, out=more)
                np.log(more, out=more)
                more *= inv_log_q[k]
                np.minimum(more, n, out=more)
                more = more.astype(np.int64)
                more.cumsum(out=more)
                more += steps
                more += pos[-1]
                pos = np.concatenate((pos, more))
            pos_lists[k] = pos
        keep = gi <= n_a[gw]
        if short.size:
            keep[np.isin(gw, short)] = False
    both_parts, n_p = [], np.zeros(n_w, dtype=np.int64)
    if gap.size:
        kept = np.flatnonzero(keep)
        n_p[:] = np.bincount(gw[kept], minlength=n_w)
        both_parts.append((gw[kept], gi[kept] - 1))
    for k in range(n_w):
        if pos_lists[k] is not None:
            pos = pos_lists[k]
            pos = pos[:pos.searchsorted(n_a[k], side="right")] - 1
            n_p[k] = pos.size
            both_parts.append((np.full(pos.size, k), pos))
        elif live[k] and p_both[k] >= 1.0:
            n_p[k] = n_a[k]
            both_parts.append((np.full(n_a[k], k), np.arange(n_a[k])))
    if len(both_parts) == 1:
        bw, bpos = both_parts[0]
    elif both_parts:
        bw = np.concatenate([b[0] for b in both_parts])
        bpos = np.concatenate([b[1] for b in both_parts])
        order = np.lexsort((bpos, bw))
        bw, bpos = bw[order], bpos[order]
    else:
        bw = bpos = np.empty(0, dtype=np.int64)
    both = bpos + (np.cumsum(n_a) - n_a)[bw]      # into the windows' A clicks, concatenated
    both_u = bpos + start_c[bw]                     # into u

    # --- per window: settings of A, the draws of end B ---
    raw_a = np.empty(int(end_a[-1]), dtype=np.uint8)
    n_x = np.empty(n_w, dtype=np.int64)
    ux_parts, raw_b_parts, same_parts = [], [], []
    for k, g in enumerate(rngs):
        na_k = int(n_a[k])
        raw_a[end_a[k] - na_k:end_a[k]] = random_words(g, (na_k + 7) // 8).view(np.uint8)[:na_k]
        n_x[k] = nx = int(g.poisson(par[k][14] * par[k][2]))
        if nx:
            ux_parts.append(g.random(nx + 1))
        nbk = int(n_p[k]) + nx
        raw_b_parts.append(random_words(g, (nbk + 7) // 8).view(np.uint8)[:nbk])
        if n_p[k]:
            same_parts.append(g.random(int(n_p[k])))
    set_a, out_a = _dyadic_bytes(raw_a, settings.probs_a)

    # --- the pairs' emission times (s) ---
    t_p = u[both_u]
    with np.errstate(divide="ignore"):
        t_p *= (t_acq_w / c_last)[bw]
    t0_ps = np.array([p[12] for p in par], dtype=np.int64)

    # --- end B: extra clicks merged with the partners, window by window ---
    n_b = n_p + n_x
    end_b = np.cumsum(n_b)
    start_b = end_b - n_b
    end_p = np.cumsum(n_p)
    start_p = end_p - n_p
    partner = np.ones(int(end_b[-1]), dtype=bool)
    t_b = np.empty(partner.size)
    if ux_parts:
        ux = np.concatenate(ux_parts)
        np.subtract(1.0, ux, out=ux)
        np.log(ux, out=ux)
        i0 = 0
        x_idx = []
        for k in np.flatnonzero(n_x):
            nx = int(n_x[k])
            seg = ux[i0:i0 + nx + 1]
            seg.cumsum(out=seg)
            tx = seg[:-1]
            tx *= par[k][2] / seg[-1]
            pos_x = t_p[start_p[k]:end_p[k]].searchsorted(tx, side="left")
            pos_x += _arange1(nx)
            pos_x += start_b[k] - 1
            x_idx.append((pos_x, tx))
            i0 += nx + 1
        px = np.concatenate([p for p, _ in x_idx])
        partner[px] = False
        t_b[px] = np.concatenate([t for _, t in x_idx])
    t_b[partner] = t_p
    set_b, out_b = _dyadic_bytes(np.concatenate(raw_b_parts) if raw_b_parts else
                                 np.empty(0, dtype=np.uint8), settings.probs_b)
    if bw.size:
        v0s = [p[8] for p in par]
        if all(v == v0s[0] for v in v0s):
            p_same = _p_same(settings, v0s[0], rot)[set_a[both], set_b[partner]]
        else:
            tabs = np.stack([_p_same(settings, v, rot) for v in v0s])
            p_same = tabs[bw, set_a[both], set_b[partner]]
        same = np.concatenate(same_parts) < p_same
        oa_p = out_a[both]
        out_b[partner] = np.where(same, oa_p, -oa_p)
    wb = _segment_ids(n_b)
    fb = np.array([(1.0 + p[10]) * PS_PER_S for p in par])
    times_b = _finish_batch(t_b * fb[wb], np.array([p[7] * PS_PER_S for p in par]), wb, t0_ps)

    out = []
    for k in range(n_w):
        p = par[k]
        sa, sb = slice(end_a[k] - n_a[k], end_a[k]), slice(start_b[k], end_b[k])
        out.append(Window(p[11], p[2], _sim_end(times_a[sa], set_a[sa], out_a[sa], settings.n_a),
                          _sim_end(times_b[sb], set_b[sb], out_b[sb], settings.n_b),
                          LinkState(p[0], p[1], p[6], p[7], p[9], p[10], p[4], p[5], p[8])))
    return out


def _finish_batch(x, light_ps, seg, t0_ps):
    """:func:`_finish_ps` (no jitter) of the windows' times ``x`` (float ps, overwritten),
    ``seg`` the window of each element, ``light_ps`` / ``t0_ps`` per window: int64."""
    if light_ps.any():
        x += light_ps[seg]
    if not x.size or np.abs(x).max() < 2.0 ** 50:
        x += _ROUND_MAGIC
        out = x.view(np.int64)
        out -= _ROUND_MAGIC_BITS
    else:
        np.rint(x, out=x)
        out = x.astype(np.int64)
    if t0_ps.any():
        out += t0_ps[seg]
    return out
