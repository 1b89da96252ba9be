"""Scenarios as data: per-end transmittance, noise and visibility (docs/physics.md §5).

Each scenario is a function of geometry arrays (``range_m``, ``zenith_rad``
per ground end, any broadcastable shape, e.g. a whole-Earth grid) returning
a :class:`counts.LinkBudget` ``(eta_a, eta_b, noise_a_hz, noise_b_hz,
visibility)`` -- or, for the swap, a :class:`counts.SwapBudget` -- that the
count level samples vectorised (:func:`counts.sample_budget_tables`).
A zenith angle >= 90 deg (below the horizon) gives transmittance 0.

Noise: background ``background_rate_hz`` at every receiving telescope, dark
counts ``dark_count_rate_hz`` at every detector (:func:`noise.noise_rate_hz`);
defaults from :class:`channel.Hardware`.
"""

from __future__ import annotations

import numpy as np

from ..earth.stations import Station
from ..units import SPEED_OF_LIGHT_M_S
from .channel import Hardware, downlink_transmittance, uplink_transmittance
from .checks import check_nonneg, check_probability
from .noise import noise_rate_hz
from .rates import LinkBudget, SwapBudget

#: Scenario names, defined here once (config, messages, graph and shadows use these).
SINGLE_DOWNLINK = "single_downlink"
SINGLE_UPLINK = "single_uplink"
DOUBLE_DOWNLINK = "double_downlink"
SWAP = "swap"
QBER = "qber"
QCS_PRECISION = "qcs_precision"
QCS_SECURE = "qcs_secure"
CONSTELLATION = "constellation"

#: Scenarios of a link of the live graph (one satellite, one or two stations).
LINK_SCENARIOS = (SINGLE_DOWNLINK, SINGLE_UPLINK, DOUBLE_DOWNLINK, SWAP)
#: Scenarios of a whole-Earth shadow.
SHADOW_SCENARIOS = LINK_SCENARIOS + (QBER, QCS_PRECISION, QCS_SECURE, CONSTELLATION)
#: Shadow scenarios defined against a reference ground point (a station or the sub-satellite point).
REFERENCED = (DOUBLE_DOWNLINK, SWAP, QBER, CONSTELLATION)
#: The reference name of the sub-satellite point at the shadow's instant.
SUBSATELLITE = "subsatellite"

#: How a shadow is computed, as named in the config (``shadow.engine``,
#: ``background.model``, ``shadow.constellation_reading``), here so that the schema and
#: ``shadow/params.py`` (which takes its defaults from the schema) share them without a
#: cycle; ``shadow/params.py`` documents them.
MONTE_CARLO, TABULATED, ASYMPTOTIC = "monte_carlo", "tabulated", "asymptotic"
ENGINES = (MONTE_CARLO, TABULATED, ASYMPTOTIC)
CONSTANT_BACKGROUND, SUN_BACKGROUND = "constant", "sun"
BACKGROUND_MODELS = (CONSTANT_BACKGROUND, SUN_BACKGROUND)
CONNECTIVITY, SWAP_TEST = "connectivity", "swap_test"
CONSTELLATION_READINGS = (CONNECTIVITY, SWAP_TEST)
#: How the live graph's count-mode windows and verdicts travel (``link_emulator.data_plane``):
#: a topic per link, or one per shard with many links a message.
PER_LINK, BATCHED = "per_link", "batched"
DATA_PLANES = (PER_LINK, BATCHED)


def verdict_n_sigma(scenario: str, n_sigma: float) -> float:
    """Confidence of a scenario's Bell verdict, in standard deviations: ``n_sigma``, except the
    QCS secure shadow, which the paper draws at 1 sigma (docs/physics.md §5.7)."""
    return 1.0 if scenario == QCS_SECURE else float(n_sigma)


def is_qcs(scenario: str) -> bool:
    """True for the clock-synchronisation scenarios (they carry a precision ``t_bin_s``)."""
    return scenario in (QCS_PRECISION, QCS_SECURE)


def _noise(hw, background_rate_hz, dark_count_rate_hz):
    """A ground end's noise; None: a station's default (:class:`..earth.stations.Station`)."""
    fields = Station.model_fields
    bkg = fields["background_rate_hz"].default if background_rate_hz is None \
        else background_rate_hz
    dc = fields["dark_count_rate_hz"].default if dark_count_rate_hz is None \
        else dark_count_rate_hz
    return bkg, dc


def single_downlink(range_m, zenith_rad, hw=Hardware(), background_rate_hz=None,  # noqa: B008
                    dark_count_rate_hz=None, visibility=1.0):
    """Source on the satellite, one photon measured on board (A), one sent down (B).

    ``eta_a = sat_detector_efficiency`` (local), ``eta_b = eta_fs eta_atm detector_efficiency``;
    noise: dark counts at the satellite, background + dark at the ground.
    ``eta_a * eta_b`` is the paper's ``eta_down``.
    """
    bkg, dc = _noise(hw, background_rate_hz, dark_count_rate_hz)
    eta_b = downlink_transmittance(range_m, zenith_rad, hw)
    eta_a = np.full(np.shape(eta_b), hw.sat_detector_efficiency)
    return LinkBudget(eta_a, eta_b, noise_rate_hz(bkg, dc, receives=False),
                      noise_rate_hz(bkg, dc, receives=True), np.asarray(visibility, dtype=float))


def single_uplink(range_m, zenith_rad, hw=Hardware(), background_rate_hz=None,  # noqa: B008
                  dark_count_rate_hz=None, visibility=1.0):
    """Source on the ground, one photon measured there (A), one sent up (B).

    ``eta_a = detector_efficiency`` (local), ``eta_b = eta_fs(w0 = r_gs, r = r_sat)
    eta_atm sat_detector_efficiency``; noise: dark counts on the ground, background + dark
    at the satellite's receiving telescope.
    """
    bkg, dc = _noise(hw, background_rate_hz, dark_count_rate_hz)
    eta_b = uplink_transmittance(range_m, zenith_rad, hw)
    eta_a = np.full(np.shape(eta_b), hw.detector_efficiency)
    return LinkBudget(eta_a, eta_b, noise_rate_hz(bkg, dc, receives=False),
                      noise_rate_hz(bkg, dc, receives=True), np.asarray(visibility, dtype=float))


def double_downlink(range_a_m, zenith_a_rad, range_b_m, zenith_b_rad,
                    hw=Hardware(),  # noqa: B008
                    background_rate_a_hz=None, background_rate_b_hz=None,
                    dark_count_rate_a_hz=None, dark_count_rate_b_hz=None, visibility=1.0):
    """Source on the satellite, one photon to each of two ground stations A and B.

    Both ends are ground ends (``eta_fs eta_atm detector_efficiency`` each, no
    ``sat_detector_efficiency``); noise may differ per station (asymmetric noise).
    """
    bkg_a, dc_a = _noise(hw, background_rate_a_hz, dark_count_rate_a_hz)
    bkg_b, dc_b = _noise(hw, background_rate_b_hz, dark_count_rate_b_hz)
    eta_a = downlink_transmittance(range_a_m, zenith_a_rad, hw)
    eta_b = downlink_transmittance(range_b_m, zenith_b_rad, hw)
    return LinkBudget(eta_a, eta_b, noise_rate_hz(bkg_a, dc_a), noise_rate_hz(bkg_b, dc_b),
                      np.asarray(visibility, dtype=float))


def swap(range_a_m, zenith_a_rad, range_b_m, zenith_b_rad, swap_probability,
         hw=Hardware(),  # noqa: B008
         background_rate_a_hz=None, background_rate_b_hz=None,
         dark_count_rate_a_hz=None, dark_count_rate_b_hz=None):
    """Two independent single downlinks joined by an entanglement swap on board.

    Each downlink is :func:`single_downlink` (on-board end ``sat_detector_efficiency``,
    standing for the memory; ground end ``eta_fs eta_atm detector_efficiency``).  The
    swap succeeds with probability ``swap_probability``; a failed swap delivers an
    uncorrelated pair.  Both downlinks must deliver within one run
    (``t_acq`` = memory coherence time); see :func:`counts.sample_swap_tables`.
    """
    a = single_downlink(range_a_m, zenith_a_rad, hw, background_rate_a_hz, dark_count_rate_a_hz)
    b = single_downlink(range_b_m, zenith_b_rad, hw, background_rate_b_hz, dark_count_rate_b_hz)
    return SwapBudget(a, b, check_probability("swap_probability", swap_probability))


def qcs_time_bin_s(range_rate_m_s, eta, n_min=30, source_rate_hz=1e7):
    """Quantum clock synchronisation precision ``t_bin = N_min |v_rad| / (R eta c)``.

    ``range_rate_m_s`` the radial velocity dL/dt, ``eta`` the total
    transmissivity of the link (e.g. the paper's ``eta_up``: product of
    both ends' transmittances).  ``inf`` where ``eta = 0``.
    """
    v = np.asarray(range_rate_m_s, dtype=float)
    if np.isnan(v).any():
        raise ValueError("range_rate_m_s contains NaN")
    eta = check_probability("eta", eta)
    n = check_nonneg("n_min", n_min)
    r = check_nonneg("source_rate_hz", source_rate_hz)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = n * np.abs(v) / (r * eta * SPEED_OF_LIGHT_M_S)
    return np.where(eta > 0, t, np.inf)


def qcs_precision_mask(t_bin_s, target_s=1e-9):
    """Precision shadow: True where ``t_bin_s <= target_s`` (paper: 1 ns)."""
    return np.asarray(t_bin_s) <= target_s
