"""Coincidence rates of a link (docs/physics.md §3, §7).

A link has per-end transmittances ``eta_a``, ``eta_b`` (probability that each photon of a
pair gives a click at that end), noise click rates ``noise_a_hz``, ``noise_b_hz``, pair rate
``R = source_rate_hz`` and coincidence window ``coincidence_window_s`` (tau_c).  Two
accidental models (:data:`ACCIDENTAL_MODELS`):

``"physical"`` (default)
    Singles ``S_X = R eta_X + n_X``; true coincidences ``T = R eta_A eta_B w`` with ``w``
    the fraction of true pairs inside the window given Gaussian timing jitter (1 without
    jitter); accidentals ``A = S_A S_B tau_c``: every uncorrelated click pair inside the
    window, multi-pair included (``R tau_c`` = 1 % at 10 MHz, 1 ns caps V near 0.99).
    First order in ``S_X tau_c`` (the click level's double-click merging and the one-to-one
    pairing change counts at order ``S_X tau_c``).

``"paper"``
    The paper's time-step model: time step ``tau_c = 1/R`` (the ``coincidence_window_s``
    argument is ignored), one pair per step, accidentals only from a noise click coinciding
    with a photon or another noise click: ``A = eta_A n_B + eta_B n_A + n_A n_B / R`` (Hz),
    no multi-pair term; ``T = R eta_A eta_B``; no jitter.

A true pair's outcomes follow the Born rule for a singlet of visibility V
(:func:`.bell.true_pair_outcome_probabilities`); accidental outcomes are uniform.  Settings
are picked independently at each end with the :class:`.bell.Settings` probabilities.  So
each cell ``(i, j, oa, ob)`` of a run's table is Poisson with mean
``t_acq pa_i pb_j (T (1 + oa ob E_ij) / 4 + A / 4)``, independently of the other cells
(Poisson splitting; equivalent in law to a Poisson total and a multinomial split).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .bell import correlation
from .checks import check_nonneg, check_probability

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
    """Two single downlinks joined by an entanglement swap of success probability
    ``swap_probability``."""
    a: LinkBudget
    b: LinkBudget
    swap_probability: np.ndarray


def window_efficiency(coincidence_window_s, jitter_a_s=0.0, jitter_b_s=0.0):
    """Probability that a true pair's two clicks lie within ``coincidence_window_s / 2``.

    With independent Gaussian jitters of std ``jitter_a_s``, ``jitter_b_s``
    the time difference is Gaussian with ``sigma = hypot(ja, jb)``; the
    result is ``erf(tau_c / (2 sqrt 2 sigma))`` (1 without jitter).
    """
    # imported here: scipy.special costs every node's start-up, and one node uses it
    from scipy.special import erf

    tau = check_nonneg("coincidence_window_s", coincidence_window_s)
    sig = np.hypot(check_nonneg("jitter_a_s", jitter_a_s), check_nonneg("jitter_b_s", jitter_b_s))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sig > 0, erf(tau / (2.0 * np.sqrt(2.0) * np.where(sig > 0, sig, 1.0))), 1.0)


def coincidence_rates(eta_a, eta_b, noise_a_hz=0.0, noise_b_hz=0.0, source_rate_hz=1e7,
                      coincidence_window_s=1e-9, accidental_model="physical", jitter_a_s=0.0,
                      jitter_b_s=0.0):
    """True and accidental coincidence rates and singles of a link, as :class:`Rates`.

    See the module docstring for both models.  All inputs broadcast.
    """
    ea = check_probability("eta_a", eta_a)
    eb = check_probability("eta_b", eta_b)
    na = check_nonneg("noise_a_hz", noise_a_hz)
    nb = check_nonneg("noise_b_hz", noise_b_hz)
    r = check_nonneg("source_rate_hz", source_rate_hz)
    tau = check_nonneg("coincidence_window_s", coincidence_window_s)
    sa = r * ea + na
    sb = r * eb + nb
    if accidental_model == "physical":
        true = r * ea * eb * window_efficiency(tau, jitter_a_s, jitter_b_s)
        acc = sa * sb * tau
    elif accidental_model == "paper":
        if np.any(r <= 0):
            raise ValueError("source_rate_hz must be > 0 in the paper model (time step 1/R)")
        true = r * ea * eb
        acc = ea * nb + eb * na + na * nb / r
    else:
        raise ValueError(f"accidental_model must be one of {ACCIDENTAL_MODELS}, "
                         f"got {accidental_model!r}")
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



def swap_pair_law(budget, t_acq_s, source_rate_hz=1e7, coincidence_window_s=1e-9,
                  accidental_model="physical"):
    """Per-run means of heralded pairs of both downlinks and the swapped visibility.

    Each downlink X is a single downlink (:class:`LinkBudget`) delivering
    heralded satellite-ground pairs at ``T_X + A_X`` per second with
    visibility ``V_X = V0_X T_X / (T_X + A_X)``.  Returns
    ``(mu_a, mu_b, v_swap)`` with ``mu_X = (T_X + A_X) t_acq`` and
    ``v_swap = swap_probability V_a V_b``.
    """
    out = []
    for link in (budget.a, budget.b):
        r = coincidence_rates(link.eta_a, link.eta_b, link.noise_a_hz, link.noise_b_hz,
                              source_rate_hz, coincidence_window_s, accidental_model)
        mu = (r.true_hz + r.accidental_hz) * check_nonneg("t_acq_s", t_acq_s)
        out.append((mu, np.nan_to_num(expected_visibility(r, link.visibility))))
    swap_probability = check_probability("swap_probability", budget.swap_probability)
    (mu_a, v_a), (mu_b, v_b) = out
    return mu_a, mu_b, swap_probability * v_a * v_b

