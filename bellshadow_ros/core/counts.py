"""Count level: coincidence tables drawn directly from their law (physics contract §7).

Rates (shared with the click level and the tests): a link has per-end
transmittances ``eta_a``, ``eta_b`` (probability that each photon of a pair
gives a click at that end), noise click rates ``noise_a_hz``,
``noise_b_hz``, pair rate ``R = source_rate_hz`` and coincidence window
``tau_c_s``.  Two accidental models (:data:`ACCIDENTAL_MODELS`):

``"physical"`` (default)
    Singles ``S_X = R eta_X + n_X``; true coincidences
    ``T = R eta_A eta_B w`` with ``w`` the fraction of true pairs inside the
    window given Gaussian timing jitter (1 without jitter); accidentals
    ``A = S_A S_B tau_c``: every uncorrelated click pair inside the window,
    multi-pair included (``R tau_c`` = 1 % at 10 MHz, 1 ns caps V near 0.99).
    First order in ``S_X tau_c`` (the click level's double-click merging and
    the one-to-one pairing change counts at order ``S_X tau_c``).

``"paper"``
    The paper's time-step model: time step ``tau_c = 1/R`` (the ``tau_c_s``
    argument is ignored), one pair per step, accidentals only from a noise
    click coinciding with a photon or another noise click:
    ``A = eta_A n_B + eta_B n_A + n_A n_B / R`` (Hz), no multi-pair term;
    ``T = R eta_A eta_B``; no jitter.

A true pair's outcomes follow the Born rule for a singlet of visibility V
(:func:`bell.true_pair_outcome_probabilities`); accidental outcomes are
uniform.  Settings are picked independently at each end with the
:class:`bell.Settings` probabilities.  So each cell ``(i, j, oa, ob)`` of a
run's table is Poisson with mean
``t_acq pa_i pb_j (T (1 + oa ob E_ij) / 4 + A / 4)``, independently of the
other cells (Poisson splitting; equivalent in law to a Poisson total and a
multinomial split).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.special import erf

from .bell import Settings, correlation
from .channel import _check_nonneg, _check_probability

ACCIDENTAL_MODELS = ("physical", "paper")


class Rates(NamedTuple):
    """Rates of one link (Hz), arrays broadcast over the inputs' shape."""
    true_hz: np.ndarray
    accidental_hz: np.ndarray
    singles_a_hz: np.ndarray
    singles_b_hz: np.ndarray


class LinkBudget(NamedTuple):
    """A link as count-level data: per-end transmittance, noise rate (Hz), source visibility."""
    eta_a: np.ndarray
    eta_b: np.ndarray
    noise_a_hz: np.ndarray
    noise_b_hz: np.ndarray
    visibility: np.ndarray = 1.0


class SwapBudget(NamedTuple):
    """Two single downlinks joined by an entanglement swap of success probability ``p_sw``."""
    a: LinkBudget
    b: LinkBudget
    p_sw: np.ndarray


def window_efficiency(tau_c_s, jitter_a_s=0.0, jitter_b_s=0.0):
    """Probability that a true pair's two clicks lie within ``tau_c_s / 2``.

    With independent Gaussian jitters of std ``jitter_a_s``, ``jitter_b_s``
    the time difference is Gaussian with ``sigma = hypot(ja, jb)``; the
    result is ``erf(tau_c / (2 sqrt 2 sigma))`` (1 without jitter).
    """
    tau = _check_nonneg("tau_c_s", tau_c_s)
    sig = np.hypot(_check_nonneg("jitter_a_s", jitter_a_s), _check_nonneg("jitter_b_s", jitter_b_s))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sig > 0, erf(tau / (2.0 * np.sqrt(2.0) * np.where(sig > 0, sig, 1.0))), 1.0)


def coincidence_rates(eta_a, eta_b, noise_a_hz=0.0, noise_b_hz=0.0, source_rate_hz=1e7,
                      tau_c_s=1e-9, model="physical", jitter_a_s=0.0, jitter_b_s=0.0):
    """True and accidental coincidence rates and singles of a link, as :class:`Rates`.

    See the module docstring for both models.  All inputs broadcast.
    """
    ea = _check_probability("eta_a", eta_a)
    eb = _check_probability("eta_b", eta_b)
    na = _check_nonneg("noise_a_hz", noise_a_hz)
    nb = _check_nonneg("noise_b_hz", noise_b_hz)
    r = _check_nonneg("source_rate_hz", source_rate_hz)
    tau = _check_nonneg("tau_c_s", tau_c_s)
    sa = r * ea + na
    sb = r * eb + nb
    if model == "physical":
        true = r * ea * eb * window_efficiency(tau, jitter_a_s, jitter_b_s)
        acc = sa * sb * tau
    elif model == "paper":
        if np.any(r <= 0):
            raise ValueError("source_rate_hz must be > 0 in the paper model (time step 1/R)")
        true = r * ea * eb
        acc = ea * nb + eb * na + na * nb / r
    else:
        raise ValueError(f"model must be one of {ACCIDENTAL_MODELS}, got {model!r}")
    return Rates(true, acc, sa, sb)


def expected_visibility(rates, visibility=1.0):
    """Visibility of the coincidences, ``V0 T / (T + A)`` (NaN if no coincidences)."""
    t, a = np.asarray(rates.true_hz), np.asarray(rates.accidental_hz)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(visibility) * t / (t + a)


def half_cell_means(true_counts, acc_counts, settings, visibility=1.0, rotation_rad=0.0):
    """Mean counts of one ``++`` (= ``--``) cell and one ``+-`` (= ``-+``) cell.

    ``true_counts`` / ``acc_counts``: mean true and accidental coincidences
    per run (any shape ``(...)``).  Returns an array ``(..., nA, nB, 2)``:
    ``[..., 0]`` the mean of each equal-outcome cell, ``[..., 1]`` of each
    opposite-outcome cell.
    """
    e = correlation(settings, visibility, rotation_rad)
    pa = np.asarray(settings.probs_a)[:, None]
    pb = np.asarray(settings.probs_b)[None, :]
    t = np.asarray(true_counts, dtype=float)[..., None, None]
    a = np.asarray(acc_counts, dtype=float)[..., None, None]
    w = pa * pb / 4.0
    same = w * (t * (1.0 + e) + a)
    diff = w * (t * (1.0 - e) + a)
    return np.stack(np.broadcast_arrays(same, diff), axis=-1)


def cell_means(true_counts, acc_counts, settings, visibility=1.0, rotation_rad=0.0):
    """Mean count of every cell, shape (..., nA, nB, 2, 2) (see :func:`half_cell_means`)."""
    h = half_cell_means(true_counts, acc_counts, settings, visibility, rotation_rad)
    out = np.empty(h.shape[:-1] + (2, 2))
    out[..., 0, 0] = out[..., 1, 1] = h[..., 0]
    out[..., 0, 1] = out[..., 1, 0] = h[..., 1]
    return out


_GROUP_MAX_MEAN = 40.0
"""Largest mean of a group total drawn as one Poisson and split fairly (N <= 63 then
except with probability ~1e-5, and larger N still split exactly by ``rng.binomial``)."""


def _binomial_half(rng, n):
    """Binomial(n, 1/2) for a uint64 array ``n``: popcount of n random bits (n <= 63).

    Larger ``n`` (rare by construction) fall back to ``rng.binomial``.
    """
    if n.size and int(n.max()) > 63:
        out = np.empty(n.shape, dtype=np.uint64)
        small = n <= 63
        out[small] = _binomial_half(rng, n[small])
        out[~small] = rng.binomial(n[~small].astype(np.int64), 0.5)
        return out
    bits = rng.bit_generator.random_raw(n.shape)
    mask = np.left_shift(np.uint64(1), n)
    mask -= np.uint64(1)
    bits &= mask
    return np.bitwise_count(bits)  # uint8; promoted by the caller's arithmetic


def equal_mean_groups(settings, rotation_rad=0.0):
    """Partition the cells (flat index over nA*nB*2*2) into groups of equal mean.

    Cells ``(i, j, oa, ob)`` have mean ``w_ij (T (1 + oa ob V e_ij) + A)`` with
    ``w_ij = pa_i pb_j / 4`` and ``e_ij`` the unit-visibility correlator, so
    cells with equal ``(w_ij, oa ob e_ij)`` have equal means for every T, A,
    V.  Returns a list of ``(cells, w, ee)``; every group has a power-of-two
    size (larger classes are cut into such chunks), so a group total can be
    split into its cells by fair coin splits.  A scalar ``rotation_rad``
    gives scalar ``ee``; an array rotation gives the always-equal pairs
    ``{++, --}`` and ``{+-, -+}`` with ``ee`` arrays of the rotation's shape.
    """
    rot = np.asarray(rotation_rad, dtype=float)
    na, nb = settings.n_a, settings.n_b
    w = np.asarray(settings.probs_a)[:, None] * np.asarray(settings.probs_b)[None, :] / 4.0
    if rot.size != 1:
        e = correlation(settings, 1.0, rot)
        groups = []
        for i in range(na):
            for j in range(nb):
                base = (i * nb + j) * 4
                groups.append((np.array([base, base + 3]), w[i, j], e[..., i, j]))
                groups.append((np.array([base + 1, base + 2]), w[i, j], -e[..., i, j]))
        return groups
    e = correlation(settings, 1.0, float(rot.reshape(-1)[0]))
    sign = np.array([[1.0, -1.0], [-1.0, 1.0]])
    ee = (e[..., None, None] * sign).ravel()
    ww = np.broadcast_to(w[..., None, None], e.shape + (2, 2)).ravel()
    classes = {}
    for c, key in enumerate(zip(np.round(ww, 14) + 0.0, np.round(ee, 12) + 0.0)):
        classes.setdefault(key, []).append(c)
    groups = []
    for (wk, ek), cells in classes.items():
        while cells:
            size = 1 << (len(cells).bit_length() - 1)
            groups.append((np.array(cells[:size]), ww[cells[0]], ee[cells[0]]))
            cells = cells[size:]
    return groups


def _sample_cells(rng, group_means, groups, n_cells):
    """Independent Poisson draws for every cell, exactly in law; int64 (n_cells, M).

    ``group_means[k]`` (M,) is the mean of each cell of group ``groups[k]``.
    Where a group's total mean is small, draw the total ``N ~ Poisson(sum)``
    and split it into its 2**L cells by L levels of ``Binomial(n, 1/2)``
    (Poisson splitting: the parts are independent Poisson, exactly);
    elsewhere draw each cell directly.
    """
    m = group_means[0].size
    out = np.empty((n_cells, m), dtype=np.int64)
    for g, lam_g in zip(groups, group_means):
        size = g.size
        small = (lam_g * size <= _GROUP_MAX_MEAN) if size > 1 else np.zeros(m, dtype=bool)
        all_small = bool(small.all())
        si = None if all_small else np.flatnonzero(small)
        if all_small or si.size:
            tot = lam_g * size if all_small else lam_g[si] * size
            arr = rng.poisson(tot).view(np.uint64)[None, :]
            while arr.shape[0] < size:
                a = _binomial_half(rng, arr)
                nxt = np.empty((2 * arr.shape[0], arr.shape[1]), dtype=np.uint64)
                nxt[: arr.shape[0]] = a
                np.subtract(arr, a, out=nxt[arr.shape[0]:])
                arr = nxt
            arr = arr.view(np.int64)
            if all_small:
                out[g, :] = arr
                continue
            out[g[:, None], si[None, :]] = arr
        bi = np.flatnonzero(~small)
        if bi.size:
            out[g[:, None], bi[None, :]] = rng.poisson(lam_g[bi], size=(size, bi.size))
    return out


def _check_n_runs(n_runs):
    if isinstance(n_runs, bool) or int(n_runs) != n_runs or n_runs < 1:
        raise ValueError(f"n_runs must be a positive integer, got {n_runs!r}")
    return int(n_runs)


def _runs_shape(arrays, n_runs, per_run):
    """Broadcast inputs; with ``per_run`` their last axis is the runs axis."""
    b = np.broadcast_shapes(*(np.shape(x) for x in arrays))
    if per_run:
        if len(b) == 0 or b[-1] not in (1, n_runs):
            raise ValueError(
                f"per_run=True: inputs need a trailing runs axis of length 1 or n_runs={n_runs}, "
                f"got broadcast shape {b}")
        return b[:-1] + (n_runs,)
    return b + (n_runs,)


def sample_tables(rng, eta_a, eta_b, noise_a_hz, noise_b_hz, t_acq_s, n_runs,
                  settings=None, source_rate_hz=1e7, tau_c_s=1e-9, model="physical",
                  visibility=1.0, rotation_rad=0.0, jitter_a_s=0.0, jitter_b_s=0.0,
                  per_run=False):
    """Draw ``n_runs`` coincidence tables per link: int64 (..., n_runs, nA, nB, 2, 2).

    ``eta_a``, ``eta_b``, ``noise_a_hz``, ``noise_b_hz``, ``t_acq_s``,
    ``visibility``, ``rotation_rad`` broadcast to a batch shape ``(...)``
    (e.g. a whole grid), and every run of every link is drawn at once.
    Geometry moving between runs: pass ``per_run=True`` and give the inputs
    a trailing runs axis (length ``n_runs``, or 1 for a quantity constant
    over the runs); the batch shape is then the leading axes.
    ``settings`` defaults to :meth:`Settings.chsh`; ``model`` is
    ``"physical"`` or ``"paper"`` (module docstring).  Every draw comes from
    ``rng`` (a ``numpy.random.Generator``).
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    n_runs = _check_n_runs(n_runs)
    settings = Settings.chsh() if settings is None else settings
    t_acq = _check_nonneg("t_acq_s", t_acq_s)
    v = _check_nonneg("visibility", visibility)
    if (v > 1).any():
        raise ValueError("visibility must be in [0, 1]")
    rot = np.asarray(rotation_rad, dtype=float)
    if np.isnan(rot).any():
        raise ValueError("rotation_rad contains NaN")
    rates = coincidence_rates(eta_a, eta_b, noise_a_hz, noise_b_hz, source_rate_hz, tau_c_s,
                              model, jitter_a_s, jitter_b_s)
    shape = _runs_shape((rates.true_hz, rates.accidental_hz, t_acq, v, rot), n_runs, per_run)
    if not per_run:
        expand = lambda x: np.asarray(x)[..., None]
        t_true, t_acc = expand(rates.true_hz * t_acq), expand(rates.accidental_hz * t_acq)
        v, rot = expand(v), expand(rot)
    else:
        t_true, t_acc = rates.true_hz * t_acq, rates.accidental_hz * t_acq
    cells = (settings.n_a, settings.n_b, 2, 2)
    groups = equal_mean_groups(settings, rot if rot.size != 1 else float(rot.reshape(-1)[0]))
    means = []
    for cells_g, w, ee in groups:
        lam = w * (t_true * (1.0 + v * ee) + t_acc)
        means.append(np.ascontiguousarray(np.broadcast_to(lam, shape)).reshape(-1))
    out = _sample_cells(rng, means, [g for g, _, _ in groups], int(np.prod(cells)))
    return np.ascontiguousarray(out.T).reshape(shape + cells)


def sample_budget_tables(rng, budget, t_acq_s, n_runs, settings=None, source_rate_hz=1e7,
                         tau_c_s=1e-9, model="physical", per_run=False, **kw):
    """:func:`sample_tables` for a :class:`LinkBudget` (or :func:`sample_swap_tables` for a :class:`SwapBudget`)."""
    if isinstance(budget, SwapBudget):
        return sample_swap_tables(rng, budget, t_acq_s, n_runs, settings, source_rate_hz,
                                  tau_c_s, model, per_run=per_run)
    return sample_tables(rng, budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
                         t_acq_s, n_runs, settings, source_rate_hz, tau_c_s, model,
                         visibility=budget.visibility, per_run=per_run, **kw)


def swap_pair_law(budget, t_acq_s, source_rate_hz=1e7, tau_c_s=1e-9, model="physical"):
    """Per-run means of heralded pairs of both downlinks and the swapped visibility.

    Each downlink X is a single downlink (:class:`LinkBudget`) delivering
    heralded satellite-ground pairs at ``T_X + A_X`` per second with
    visibility ``V_X = V0_X T_X / (T_X + A_X)``.  Returns
    ``(mu_a, mu_b, v_swap)`` with ``mu_X = (T_X + A_X) t_acq`` and
    ``v_swap = p_sw V_a V_b``.
    """
    out = []
    for link in (budget.a, budget.b):
        r = coincidence_rates(link.eta_a, link.eta_b, link.noise_a_hz, link.noise_b_hz,
                              source_rate_hz, tau_c_s, model)
        mu = (r.true_hz + r.accidental_hz) * _check_nonneg("t_acq_s", t_acq_s)
        out.append((mu, np.nan_to_num(expected_visibility(r, link.visibility))))
    p_sw = _check_probability("p_sw", budget.p_sw)
    (mu_a, v_a), (mu_b, v_b) = out
    return mu_a, mu_b, p_sw * v_a * v_b


def sample_swap_tables(rng, budget, t_acq_s, n_runs, settings=None, source_rate_hz=1e7,
                       tau_c_s=1e-9, model="physical", per_run=False):
    """Tables of the swap scenario (contract §5.4), int64 (..., n_runs, nA, nB, 2, 2).

    Both downlinks must deliver within one run (``t_acq_s`` = memory
    coherence time): per run ``N_a ~ Poisson(mu_a)``, ``N_b ~
    Poisson(mu_b)`` heralded pairs (:func:`swap_pair_law`) and
    ``min(N_a, N_b)`` swaps.  A swap succeeds with probability ``p_sw``;
    a failed swap delivers an uncorrelated pair, so the swapped pairs have
    visibility ``p_sw V_a V_b`` and S scales with ``p_sw``.  The
    ``min(N_a, N_b)`` pairs are split multinomially over settings and
    outcomes (ground settings picked per detection).  ``per_run`` as in
    :func:`sample_tables`.
    """
    n_runs = _check_n_runs(n_runs)
    settings = Settings.chsh() if settings is None else settings
    mu_a, mu_b, v = swap_pair_law(budget, t_acq_s, source_rate_hz, tau_c_s, model)
    shape = _runs_shape((mu_a, mu_b, v), n_runs, per_run)
    if not per_run:
        mu_a, mu_b, v = (np.asarray(x)[..., None] for x in (mu_a, mu_b, v))
    mu_a, mu_b, v = (np.broadcast_to(x, shape) for x in (mu_a, mu_b, v))
    n = np.minimum(rng.poisson(mu_a), rng.poisson(mu_b))
    from .bell import true_pair_outcome_probabilities
    p = true_pair_outcome_probabilities(settings, v)
    p = p * (np.asarray(settings.probs_a)[:, None] * np.asarray(settings.probs_b)[None, :])[..., None, None]
    flat = p.reshape(shape + (-1,))
    flat = flat / flat.sum(axis=-1, keepdims=True)
    tab = rng.multinomial(n, flat)
    return tab.reshape(shape + (settings.n_a, settings.n_b, 2, 2)).astype(np.int64)
