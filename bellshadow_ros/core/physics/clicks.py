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
    bounds,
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


_LAW_SCALARS = (("eta_a", 1.0), ("eta_b", 1.0), ("t_acq_s", None), ("source_rate_hz", None),
                ("noise_a_hz", None), ("noise_b_hz", None), ("light_time_a_s", None),
                ("light_time_b_s", None), ("visibility", 1.0))


def _law_error(raw):
    """Raise the ValueError naming the first number of ``raw`` (:func:`_window_law`'s order)
    that is out of range."""
    for (name, hi), x in zip(_LAW_SCALARS, raw):
        _check_scalar(name, x, hi)
    for name, x in zip(("light_time_rate_a", "light_time_rate_b", "t_start_s"), raw[9:]):
        _finite(name, x)
    raise ValueError("light_time_rate_a/b must be in (-1, 1)")


def _window_law(st, t_start_s, t_acq_s, source_rate_hz, noise_a_hz, noise_b_hz, visibility):
    """The :class:`WindowLaw` of link state ``st`` (its None fields from the defaults given);
    ValueError naming the number that is out of range."""
    raw = (st.eta_a, st.eta_b, t_acq_s, source_rate_hz,
           noise_a_hz if st.noise_a_hz is None else st.noise_a_hz,
           noise_b_hz if st.noise_b_hz is None else st.noise_b_hz,
           st.light_time_a_s, st.light_time_b_s,
           visibility if st.visibility is None else st.visibility,
           st.light_time_rate_a, st.light_time_rate_b, t_start_s)
    try:
        ea, eb, t_acq, r, na, nb, lta, ltb, v0, ra, rb, t_start = map(float, raw)
        ok = (0.0 <= ea <= 1.0 and 0.0 <= eb <= 1.0 and t_acq >= 0.0 and r >= 0.0
              and na >= 0.0 and nb >= 0.0 and lta >= 0.0 and ltb >= 0.0 and 0.0 <= v0 <= 1.0
              and -1.0 < ra < 1.0 and -1.0 < rb < 1.0 and math.isfinite(t_start))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        _law_error(raw)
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
    return simulate_windows([rng], [link], t_acq_s, settings, source_rate_hz, 0.0, 0.0,
                            [t_start_s], jitter_a_s, jitter_b_s, 1.0, rotation_rad)[0]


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
    if not all([isinstance(g, np.random.Generator) for g in rngs]):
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
    n_a, p_both, len_c, len_g = [], [], [], []
    for g, w in zip(rngs, laws):
        n, q = int(g.poisson(w.total_a_hz * w.t_acq_s)), w.p_both
        n_a.append(n)
        p_both.append(q)
        len_c.append(n + 1 if n else 0)
        len_g.append(gap_count(n, q) if n and 0.0 < q < 1.0 else 0)
    cc, gg, aa = bounds(len_c), bounds(len_g), bounds(n_a)
    # one window's A times are made in place in its (fresh) uniforms; a batch's in their own array
    u = scratch(("batch", "u"), cc[-1], float) if n_w > 1 else None
    u = np.empty(cc[-1]) if u is None else u
    gap = scratch(("batch", "gap"), gg[-1], float)
    gap = np.empty(gg[-1]) if gap is None else gap
    for k, g in enumerate(rngs):
        if len_c[k]:
            g.random(out=u[cc[k]:cc[k + 1]])
            if len_g[k]:
                g.random(out=gap[gg[k]:gg[k + 1]])
    if u.size:
        np.subtract(1.0, u, out=u)
        np.log(u, out=u)
    # per window: partial sums (sorted times)
    scale_p = [0.0] * n_w    # emission time (s) per partial sum
    for k, w in enumerate(laws):
        if n_a[k]:
            seg = u[cc[k]:cc[k + 1]]
            seg.cumsum(out=seg)
            scale_p[k] = w.t_acq_s / seg[-1]
    # the A clicks whose pair is also detected at B, and the pairs' emission times (s)
    bw, bpos = bernoulli_successes(rngs, gap, len_g, n_a, p_both)
    if bw is None:  # one window
        n_p, both, both_u = [bpos.size], bpos, bpos
    else:
        n_p = np.bincount(bw, minlength=n_w).tolist()
        both = bpos + np.array(aa[:-1])[bw]      # into the windows' A clicks, concatenated
        both_u = bpos + np.array(cc[:-1])[bw]    # into u
    t_p = u[both_u]
    t_p *= scale_p[0] if bw is None else np.array(scale_p)[bw]
    # end A's detection times in float ps
    x = u[:aa[-1]] if n_w == 1 else np.empty(aa[-1])
    for k, w in enumerate(laws):
        if n_a[k]:
            seg = u[cc[k]:cc[k + 1]]
            xs = x[aa[k]:aa[k + 1]]
            np.multiply(seg[:-1], (1.0 + w.link.light_time_rate_a) * PS_PER_S * w.t_acq_s
                        / seg[-1], out=xs)
            if w.link.light_time_a_s:
                xs += w.link.light_time_a_s * PS_PER_S

    # --- per window: A's settings and jitter, the draws of end B ---
    draws_a, draws_b = SettingDraws(settings.probs_a), SettingDraws(settings.probs_b)
    n_x = [0] * n_w
    ux_parts, same_parts, jit_a, jit_b = [], [], [], []
    for k, (g, w) in enumerate(zip(rngs, laws)):
        draws_a.draw(g, n_a[k])
        if ja and n_a[k]:
            jit_a.append(g.standard_normal(n_a[k]))
        n_x[k] = nx = int(g.poisson(w.extra_b_hz * w.t_acq_s))
        if nx:
            ux_parts.append(g.random(nx + 1))
        draws_b.draw(g, n_p[k] + nx)
        if n_p[k]:
            same_parts.append(g.random(n_p[k]))
        if jb and n_p[k] + nx:
            jit_b.append(g.standard_normal(n_p[k] + nx))
    set_a, out_a = draws_a.made()
    t0_ps = [w.t0_ps for w in laws]
    times_a = _finish(x, jit_a, ja, aa, t0_ps)

    # --- end B: extra clicks merged with the partners, window by window ---
    n_b = [p + q for p, q in zip(n_p, n_x)]
    bb, pp = bounds(n_b), bounds(n_p)
    partner = np.empty(bb[-1], dtype=bool)
    partner.fill(True)
    t_b = np.empty(bb[-1])
    if ux_parts:
        ux = np.concatenate(ux_parts) if len(ux_parts) > 1 else ux_parts[0]
        np.subtract(1.0, ux, out=ux)
        np.log(ux, out=ux)
        i0 = 0
        x_pos, x_t = [], []
        for k, nx in enumerate(n_x):
            if not nx:
                continue
            seg = ux[i0:i0 + nx + 1]
            seg.cumsum(out=seg)
            tx = seg[:-1]
            tx *= laws[k].t_acq_s / seg[-1]
            pos_x = t_p[pp[k]:pp[k + 1]].searchsorted(tx, side="left")
            pos_x += arange1(nx)
            pos_x += bb[k] - 1
            x_pos.append(pos_x)
            x_t.append(tx)
            i0 += nx + 1
        px = np.concatenate(x_pos) if len(x_pos) > 1 else x_pos[0]
        partner[px] = False
        t_b[px] = np.concatenate(x_t) if len(x_t) > 1 else x_t[0]
    t_b[partner] = t_p
    set_b, out_b = draws_b.made()
    if both.size:  # Born rule for the partners, conditioned on A's (uniform) outcome
        v0s = [w.link.visibility for w in laws]
        if all(v == v0s[0] for v in v0s):
            ps = p_same(settings, v0s[0], rot)[set_a[both], set_b[partner]]
        else:
            tabs = np.stack([p_same(settings, v, rot) for v in v0s])
            ps = tabs[bw, set_a[both], set_b[partner]]
        same = (np.concatenate(same_parts) if len(same_parts) > 1 else same_parts[0]) < ps
        oa_p = out_a[both]
        out_b[partner] = np.where(same, oa_p, -oa_p)
    if n_w == 1:
        lk = laws[0].link
        t_b *= (1.0 + lk.light_time_rate_b) * PS_PER_S
        if lk.light_time_b_s:
            t_b += lk.light_time_b_s * PS_PER_S
    else:
        wb = segment_ids(np.asarray(n_b))
        t_b *= np.array([(1.0 + w.link.light_time_rate_b) * PS_PER_S for w in laws])[wb]
        light_b = [w.link.light_time_b_s * PS_PER_S for w in laws]
        if any(light_b):
            t_b += np.array(light_b)[wb]
    times_b = _finish(t_b, jit_b, jb, bb, t0_ps)

    out = []
    for k, w in enumerate(laws):
        if n_w == 1:
            ea, eb = (times_a, set_a, out_a), (times_b, set_b, out_b)
        else:
            ea = times_a[aa[k]:aa[k + 1]], set_a[aa[k]:aa[k + 1]], out_a[aa[k]:aa[k + 1]]
            eb = times_b[bb[k]:bb[k + 1]], set_b[bb[k]:bb[k + 1]], out_b[bb[k]:bb[k + 1]]
        ea = _sort_end(*ea) if ja else ea
        eb = _sort_end(*eb) if jb else eb
        out.append(Window(w.t_start_s, w.t_acq_s, sim_end(*ea, settings.n_a),
                          sim_end(*eb, settings.n_b), w.link))
    return out


def _finish(x, jitter, jitter_s, starts, t0_ps):
    """Detection times (int64 ps) of the windows' clicks from ``x`` (float ps since each
    window's start, light time included; overwritten; sorted and >= 0 in each window
    without jitter): + jitter (the windows' normal draws ``jitter`` times ``jitter_s``),
    rounded to the nearest ps, + each window's ``t0_ps`` (window ``k``: ``x[starts[k]:
    starts[k + 1]]``)."""
    if jitter:
        z = np.concatenate(jitter) if len(jitter) > 1 else jitter[0]
        z *= jitter_s * PS_PER_S
        x += z
        out = round_ps(x)
    elif len(starts) == 2:  # one window
        return round_ps(x, x[0], x[-1], t0_ps[0]) if x.size else x.view(np.int64)
    else:  # each window sorted: its ends bound it
        ends = np.array(starts)
        nz = ends[1:] > ends[:-1]
        out = round_ps(x, x[ends[:-1][nz]].min(), x[ends[1:][nz] - 1].max()) if nz.any() \
            else x.view(np.int64)
    for k, t0 in enumerate(t0_ps):
        if t0 and starts[k + 1] > starts[k]:
            out[starts[k]:starts[k + 1]] += t0
    return out
