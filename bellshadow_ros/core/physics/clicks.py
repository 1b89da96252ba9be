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
rate ``R (1 - eta_A) eta_B + n_B``.  The draws (:mod:`.click_draws`) come from
each window's own generator in this order: the number of A clicks, their
times, the gaps between those paired at B, A's settings and outcomes, A's
jitter, the number of B's other clicks, their times, B's settings and
outcomes, the Born-rule draws of the partners, B's jitter.

Time tags are int64 picoseconds of detection time (the convention of
:mod:`.click_records`, whose records this module makes).  Noise clicks are
uniform in the window's detection interval.

:func:`simulate_windows` simulates several windows at once (one generator per window); the
per-window cost of many small array calls is paid once per batch.  :func:`simulate_window`
is a batch of one.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..units import PS_PER_S
from .bell import Settings
from .click_draws import (
    SettingDraws,
    arange1,
    bernoulli_successes,
    gap_count,
    p_same,
    round_ps,
    segment_ids,
)
from .click_records import (
    EndClicks,
    LinkState,
    Window,
    light_time_offset_ps,
    sim_end,
    simulated_n_settings,
    start_ps,
)
from .scratch import scratch

__all__ = ["EndClicks", "LinkState", "Window", "light_time_offset_ps", "simulate_window",
           "simulate_windows", "simulated_n_settings"]


class WindowLaw(NamedTuple):
    """The checked numbers of one window of :func:`simulate_windows`."""
    link: LinkState          # floats; noise and visibility filled in
    t_start_s: float
    t_acq_s: float
    t0_ps: int               # t_start_s in whole ps
    source_rate_hz: float
    total_a_hz: float        # rate of all A clicks, emission frame
    p_both: float            # probability that an A click's pair is detected at B too
    extra_b_hz: float        # rate of the B clicks without an A partner, emission frame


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


def _finite(name, x):
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite")
    return v


def _window_law(st, t_start_s, t_acq_s, source_rate_hz, noise_a_hz, noise_b_hz, visibility):
    """The :class:`WindowLaw` of link state ``st`` (its None fields from the defaults given);
    ValueError naming the number that is out of range."""
    ea = _check_scalar("eta_a", st.eta_a, 1.0)
    eb = _check_scalar("eta_b", st.eta_b, 1.0)
    t_acq = _check_scalar("t_acq_s", t_acq_s)
    r = _check_scalar("source_rate_hz", source_rate_hz)
    na = _check_scalar("noise_a_hz", noise_a_hz if st.noise_a_hz is None else st.noise_a_hz)
    nb = _check_scalar("noise_b_hz", noise_b_hz if st.noise_b_hz is None else st.noise_b_hz)
    lta = _check_scalar("light_time_a_s", st.light_time_a_s)
    ltb = _check_scalar("light_time_b_s", st.light_time_b_s)
    v0 = _check_scalar("visibility", visibility if st.visibility is None else st.visibility, 1.0)
    ra = _finite("light_time_rate_a", st.light_time_rate_a)
    rb = _finite("light_time_rate_b", st.light_time_rate_b)
    t_start = _finite("t_start_s", t_start_s)
    if abs(ra) >= 1 or abs(rb) >= 1:
        raise ValueError("light_time_rate_a/b must be in (-1, 1)")
    # noise rate in the emission frame is n (1 + rate) so that it is n in detection time
    rate_both = r * ea * eb
    total_a = rate_both + r * ea * (1.0 - eb) + na * (1.0 + ra)
    return WindowLaw(LinkState(ea, eb, lta, ltb, ra, rb, na, nb, v0), t_start, t_acq,
                     start_ps(t_start_s), r, total_a,
                     rate_both / total_a if total_a > 0 else 0.0,
                     r * (1.0 - ea) * eb + nb * (1.0 + rb))


def simulate_window(rng, eta_a, eta_b, t_acq_s, settings=None, source_rate_hz=1e7,
                    noise_a_hz=0.0, noise_b_hz=0.0, t_start_s=0.0,
                    light_time_a_s=0.0, light_time_b_s=0.0,
                    light_time_rate_a=0.0, light_time_rate_b=0.0,
                    jitter_a_s=0.0, jitter_b_s=0.0, visibility=1.0, rotation_rad=0.0):
    """Clicks of both ends for pairs emitted in ``[t_start_s, t_start_s + t_acq_s)``.

    Scalars only (one link, one window).  Returns a :class:`Window`.  Every
    draw comes from ``rng`` (a ``numpy.random.Generator``).
    """
    link = LinkState(eta_a, eta_b, light_time_a_s, light_time_b_s, light_time_rate_a,
                     light_time_rate_b, noise_a_hz, noise_b_hz, visibility)
    return simulate_windows([rng], [link], t_acq_s, settings, source_rate_hz,
                            t_starts_s=[t_start_s], jitter_a_s=jitter_a_s,
                            jitter_b_s=jitter_b_s, rotation_rad=rotation_rad)[0]


def _sort_end(times, setting, outcome):
    if times.size > 1 and (times[1:] < times[:-1]).any():  # only with jitter
        order = np.argsort(times, kind="stable")
        times, setting, outcome = times[order], setting[order], outcome[order]
    return times, setting, outcome


def simulate_windows(rngs, links, t_acq_s, settings=None, source_rate_hz=1e7, noise_a_hz=0.0,
                     noise_b_hz=0.0, t_starts_s=None, jitter_a_s=0.0, jitter_b_s=0.0,
                     visibility=1.0, rotation_rad=0.0):
    """Clicks of several windows at once: a list of :class:`Window`.

    Window ``k`` has the link state ``links[k]`` (a :class:`LinkState`; its ``noise_*_hz``
    / ``visibility``, when not None, override the defaults given here, as in
    :func:`.streams.stream_windows`), starts at ``t_starts_s[k]`` (default ``k t_acq_s``)
    and draws from ``rngs[k]`` only: it is exactly the window :func:`simulate_window` makes
    with that generator.  The windows' arithmetic is done on all of them together, so a
    window costs much less than alone; their arrays are views of arrays shared by the batch.
    """
    settings = Settings.chsh() if settings is None else settings
    n_w = len(links)
    if t_starts_s is None:
        t_starts_s = [k * float(t_acq_s) for k in range(n_w)]
    if len(rngs) != n_w or len(t_starts_s) != n_w:
        raise ValueError("rngs, links and t_starts_s must have one entry per window")
    if any(not isinstance(g, np.random.Generator) for g in rngs):
        raise ValueError("rng must be a numpy.random.Generator")
    laws = [_window_law(st if isinstance(st, LinkState) else LinkState(*st), t0, t_acq_s,
                        source_rate_hz, noise_a_hz, noise_b_hz, visibility)
            for st, t0 in zip(links, t_starts_s)]
    ja = _check_scalar("jitter_a_s", jitter_a_s)
    jb = _check_scalar("jitter_b_s", jitter_b_s)
    rot = _finite("rotation_rad", rotation_rad)
    if not n_w:
        return []

    # --- end A: the number of clicks, their emission times (uniforms), the gaps ---
    n_a = np.array([int(g.poisson(w.total_a_hz * w.t_acq_s)) for g, w in zip(rngs, laws)],
                   dtype=np.int64)
    t_acq_w = np.array([w.t_acq_s for w in laws])
    p_both = np.array([w.p_both for w in laws])
    live = n_a > 0
    len_c = np.where(live, n_a + 1, 0)
    end_c = np.cumsum(len_c)
    start_c = end_c - len_c
    len_g = np.zeros(n_w, dtype=np.int64)  # geometric gaps where 0 < p < 1
    for k in np.flatnonzero(live & (p_both > 0.0) & (p_both < 1.0)):
        len_g[k] = gap_count(int(n_a[k]), laws[k].p_both)
    end_g = np.cumsum(len_g)
    u = scratch(("batch", "u"), int(end_c[-1]), float)
    u = np.empty(int(end_c[-1])) if u is None else u
    gap = scratch(("batch", "gap"), int(end_g[-1]), float)
    gap = np.empty(int(end_g[-1])) if gap is None else gap
    for k, g in enumerate(rngs):
        if len_c[k]:
            g.random(out=u[start_c[k]:end_c[k]])
            if len_g[k]:
                g.random(out=gap[end_g[k] - len_g[k]:end_g[k]])
    np.subtract(1.0, u, out=u)
    np.log(u, out=u)
    # per window: partial sums (sorted times), end A's detection times in float ps
    end_a = np.cumsum(n_a)
    start_a = end_a - n_a
    x = np.empty(int(end_a[-1]))
    c_last = np.zeros(n_w)
    for k in np.flatnonzero(live):
        seg = u[start_c[k]:end_c[k]]
        seg.cumsum(out=seg)
        c_last[k] = cl = seg[-1]
        w = laws[k]
        xs = x[start_a[k]:end_a[k]]
        np.multiply(seg[:-1], (1.0 + w.link.light_time_rate_a) * PS_PER_S * w.t_acq_s / cl,
                    out=xs)
        if w.link.light_time_a_s:
            xs += w.link.light_time_a_s * PS_PER_S
    # the A clicks whose pair is also detected at B
    bw, bpos = bernoulli_successes(rngs, gap, len_g, n_a, p_both)
    n_p = np.bincount(bw, minlength=n_w)
    both = bpos + start_a[bw]      # into the windows' A clicks, concatenated
    both_u = bpos + start_c[bw]    # into u

    # --- per window: A's settings and jitter, the draws of end B ---
    draws_a, draws_b = SettingDraws(settings.probs_a), SettingDraws(settings.probs_b)
    n_x = np.empty(n_w, dtype=np.int64)
    ux_parts, same_parts, jit_a, jit_b = [], [], [], []
    for k, (g, w) in enumerate(zip(rngs, laws)):
        draws_a.draw(g, int(n_a[k]))
        if ja and n_a[k]:
            jit_a.append(g.standard_normal(int(n_a[k])))
        n_x[k] = nx = int(g.poisson(w.extra_b_hz * w.t_acq_s))
        if nx:
            ux_parts.append(g.random(nx + 1))
        draws_b.draw(g, int(n_p[k]) + nx)
        if n_p[k]:
            same_parts.append(g.random(int(n_p[k])))
        if jb and n_p[k] + nx:
            jit_b.append(g.standard_normal(int(n_p[k]) + nx))
    set_a, out_a = draws_a.made()
    t0_ps = np.array([w.t0_ps for w in laws], dtype=np.int64)
    times_a = _finish(x, jit_a, ja, start_a, n_a, t0_ps)

    # --- the pairs' emission times (s) ---
    t_p = u[both_u]
    with np.errstate(divide="ignore"):
        t_p *= (t_acq_w / c_last)[bw]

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
            tx *= laws[k].t_acq_s / seg[-1]
            pos_x = t_p[start_p[k]:end_p[k]].searchsorted(tx, side="left")
            pos_x += arange1(nx)
            pos_x += start_b[k] - 1
            x_idx.append((pos_x, tx))
            i0 += nx + 1
        px = np.concatenate([p for p, _ in x_idx])
        partner[px] = False
        t_b[px] = np.concatenate([t for _, t in x_idx])
    t_b[partner] = t_p
    set_b, out_b = draws_b.made()
    if bw.size:  # Born rule for the partners, conditioned on A's (uniform) outcome
        v0s = [w.link.visibility for w in laws]
        if all(v == v0s[0] for v in v0s):
            ps = p_same(settings, v0s[0], rot)[set_a[both], set_b[partner]]
        else:
            tabs = np.stack([p_same(settings, v, rot) for v in v0s])
            ps = tabs[bw, set_a[both], set_b[partner]]
        same = np.concatenate(same_parts) < ps
        oa_p = out_a[both]
        out_b[partner] = np.where(same, oa_p, -oa_p)
    wb = segment_ids(n_b)
    fb = np.array([(1.0 + w.link.light_time_rate_b) * PS_PER_S for w in laws])
    xb = t_b * fb[wb]
    light_b = np.array([w.link.light_time_b_s * PS_PER_S for w in laws])
    if light_b.any():
        xb += light_b[wb]
    times_b = _finish(xb, jit_b, jb, start_b, n_b, t0_ps)

    out = []
    for k, w in enumerate(laws):
        ea = (times_a[start_a[k]:end_a[k]], set_a[start_a[k]:end_a[k]],
              out_a[start_a[k]:end_a[k]])
        eb = (times_b[start_b[k]:end_b[k]], set_b[start_b[k]:end_b[k]],
              out_b[start_b[k]:end_b[k]])
        ea = _sort_end(*ea) if ja else ea
        eb = _sort_end(*eb) if jb else eb
        out.append(Window(w.t_start_s, w.t_acq_s, sim_end(*ea, settings.n_a),
                          sim_end(*eb, settings.n_b), w.link))
    return out


def _finish(x, jitter, jitter_s, starts, lengths, t0_ps):
    """Detection times (int64 ps) of the windows' clicks from ``x`` (float ps since each
    window's start, light time included; overwritten): + jitter (the windows' normal draws
    ``jitter`` times ``jitter_s``), rounded to the nearest ps, + each window's ``t0_ps``."""
    if jitter:
        z = np.concatenate(jitter) if len(jitter) > 1 else jitter[0]
        z *= jitter_s * PS_PER_S
        x += z
    out = round_ps(x)
    for k in np.flatnonzero(t0_ps):
        out[starts[k]:starts[k] + lengths[k]] += t0_ps[k]
    return out
