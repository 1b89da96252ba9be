"""Per-pair link budgets of a shadow: geometry over the runs, scenario budgets, prescreen.

A (satellite, ground point) pair's geometry is taken at the first and the last run (the
satellite moving in a straight ECEF line at its velocity), each end's budget comes from
:mod:`..physics.scenarios`, and :func:`budget_runs` spreads it linearly over the runs.
:func:`pass_probability_bound` bounds a pair's chance of passing from its mean counts, so
pairs that provably fail are not sampled.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..earth.geometry import ecef_to_geodetic, enu_basis, geodetic_to_ecef
from ..physics import channel, scenarios
from ..physics.bell import Settings
from ..physics.noise import noise_rate_hz
from ..physics.rates import SwapBudget, coincidence_rates, swap_pair_law
from ..physics.scenarios import (
    CONSTELLATION,
    DOUBLE_DOWNLINK,
    QBER,
    SHADOW_SCENARIOS,
    SINGLE_DOWNLINK,
    SUBSATELLITE,
    SWAP,
    is_qcs,
)
from .params import GroundEnd, ShadowParams


def pair_geometry(sat_pos, sat_vel, g_pos, g_enu, dt_s):
    """Range (m), elevation (rad) and range rate (m/s), each (B, K), of satellites moving in a
    straight line ``sat_pos + sat_vel * dt_s[k]`` seen from ground points (B, 3); ``g_enu``:
    their east-north-up bases (B, 3, 3) or up vectors (B, 3)."""
    g_enu = np.asarray(g_enu)
    up = g_enu[:, 2, :] if g_enu.ndim == 3 else g_enu
    p = sat_pos[:, None, :] + sat_vel[:, None, :] * np.asarray(dt_s)[None, :, None]
    d = p - g_pos[:, None, :]
    rng_m = np.sqrt(np.einsum("bkj,bkj->bk", d, d))
    el = np.arcsin(np.clip(np.einsum("bkj,bj->bk", d, up) / rng_m, -1.0, 1.0))
    rr = np.einsum("bkj,bj->bk", d, sat_vel) / rng_m
    return rng_m, el, rr


def zenith(el, end: GroundEnd):
    """Zenith angle (rad) of a ground end, 90 deg (no link) below the end's elevation mask."""
    z = np.clip(0.5 * np.pi - el, 0.0, 0.5 * np.pi)
    return np.where(el >= np.radians(end.elevation_mask_deg), z, 0.5 * np.pi)


def _hw_of(hw: channel.Hardware, end: GroundEnd) -> channel.Hardware:
    """The hardware of a link to ground end ``end`` (its telescope and detector efficiency)."""
    if hw.telescope_radius_m == end.telescope_radius_m \
            and hw.detector_efficiency == end.detector_efficiency:
        return hw
    return replace(hw, telescope_radius_m=end.telescope_radius_m,
                   detector_efficiency=end.detector_efficiency)


def _per_run(x, n_runs):
    """(B, 2) values at the first and last run -> (B, n_runs), linear in between."""
    w = np.linspace(0.0, 1.0, n_runs)
    return x[:, :1] * (1.0 - w) + x[:, 1:2] * w


@dataclass
class Ends:
    """Per-pair geometry at the first and last run (B, 2) and the range rate at ``t``."""
    cell_range_m: np.ndarray
    cell_zenith_rad: np.ndarray
    rr0: np.ndarray | None = None          # (B,) range rate at t, m/s
    ref_range_m: np.ndarray | None = None
    ref_zenith_rad: np.ndarray | None = None
    swap_probability: np.ndarray | None = None  # (B,) swap probability (constellation routes)
    cell_background_rate_hz: np.ndarray | None = None  # (B, 1) with the Sun's background
    ref_background_rate_hz: np.ndarray | None = None   # (B, 1) likewise, the reference's

    def __len__(self):
        return self.cell_range_m.shape[0]


def _sat_local(p: ShadowParams):
    return p.hardware.sat_detector_efficiency, float(noise_rate_hz(p.sat_background_rate_hz,
                                                     p.sat_dark_count_rate_hz, receives=False))


def _sat_receive_noise(p: ShadowParams):
    return float(noise_rate_hz(p.sat_background_rate_hz, p.sat_dark_count_rate_hz, receives=True))


def settings_of(scenario, p):
    return Settings.qkd() if scenario == QBER else p.bell_settings


def scenario_budget(scenario, p: ShadowParams, ends: Ends, ref_end: GroundEnd | None):
    """The scenario's per-end transmittance and noise at the first and last run (B, 2), from
    :mod:`.scenarios`; the satellite's own noise (``sat_background_rate_hz``,
    ``sat_dark_count_rate_hz``) replaces the ground values at the satellite end.
    :func:`budget_runs` spreads it over the runs."""
    g = p.ground
    hw = _hw_of(p.hardware, g)
    rc, zc = ends.cell_range_m, ends.cell_zenith_rad
    _, sat_local = _sat_local(p)
    bg = g.background_rate_hz if ends.cell_background_rate_hz is None \
        else ends.cell_background_rate_hz
    if scenario == SINGLE_DOWNLINK:
        b = scenarios.single_downlink(rc, zc, hw, bg, g.dark_count_rate_hz)
        return b._replace(noise_a_hz=sat_local)
    if scenario == scenarios.SINGLE_UPLINK or is_qcs(scenario):
        b = scenarios.single_uplink(rc, zc, hw, p.sat_background_rate_hz, g.dark_count_rate_hz)
        return b._replace(noise_b_hz=_sat_receive_noise(p))
    rr, zr = ends.ref_range_m, ends.ref_zenith_rad
    hw_ref = _hw_of(p.hardware, ref_end)
    bg_ref = ref_end.background_rate_hz if ends.ref_background_rate_hz is None \
        else ends.ref_background_rate_hz
    if scenario in (DOUBLE_DOWNLINK, QBER):
        b = scenarios.double_downlink(rr, zr, rc, zc, hw, bg_ref,
                                      bg, ref_end.dark_count_rate_hz,
                                      g.dark_count_rate_hz)
        if hw_ref is not hw:
            b = b._replace(eta_a=scenarios.single_downlink(rr, zr, hw_ref).eta_b)
        return b
    if scenario in (SWAP, CONSTELLATION):
        swap_probability = (p.swap_probability if ends.swap_probability is None
                            else np.asarray(ends.swap_probability, float)[:, None])
        b = scenarios.swap(rr, zr, rc, zc, swap_probability, hw, bg_ref,
                           bg, ref_end.dark_count_rate_hz, g.dark_count_rate_hz)
        a = b.a._replace(noise_a_hz=sat_local)
        if hw_ref is not hw:
            a = a._replace(eta_b=scenarios.single_downlink(rr, zr, hw_ref).eta_b)
        return b._replace(a=a, b=b.b._replace(noise_a_hz=sat_local))
    raise ValueError(f"scenario must be one of {SHADOW_SCENARIOS}, got {scenario!r}")


def budget_runs(b, idx, n_runs):
    """Rows ``idx`` of a (B, 2) budget, every (B, 2) array spread linearly over the runs."""
    if isinstance(b, SwapBudget):
        swap_probability = np.asarray(b.swap_probability)
        return SwapBudget(budget_runs(b.a, idx, n_runs), budget_runs(b.b, idx, n_runs),
                          swap_probability[idx] if swap_probability.ndim == 2 else swap_probability)

    def f(x):
        x = np.asarray(x)
        if x.ndim == 2 and x.shape[1] == 2:
            return _per_run(x[idx], n_runs)
        return x[idx] if x.ndim == 2 else x       # (B, 1): one value a pair (the Sun's noise)
    return type(b)(*(f(x) for x in b))


def budget_upper(b):
    """A (B, 2) budget with every two-column array replaced by its row maximum (B, 1)."""
    if isinstance(b, SwapBudget):
        return SwapBudget(budget_upper(b.a), budget_upper(b.b), b.swap_probability)

    def f(x):
        x = np.asarray(x)
        return x.max(axis=1, keepdims=True) if x.ndim == 2 and x.shape[1] == 2 else x
    return type(b)(*(f(x) for x in b))


def pass_probability_bound(scenario, p: ShadowParams, budget, rates=None):
    """Upper bound (B,) on the probability that a pair's test can pass, from the mean counts.

    Bell tests pass only if every run has a coincidence in each CHSH setting pair; a run's
    chance of that is at most ``1 - exp(-mu)`` (Poisson counts) or ``min(1, mu)`` (swap:
    Markov), ``mu`` the smallest mean count of a CHSH setting pair.  ``qber`` needs one
    key-basis coincidence: at most ``min(1, sum of the mean key-basis counts)``.
    ``rates``: a single link budget's :func:`coincidence_rates`, if already computed.
    """
    settings = settings_of(scenario, p)
    w = np.asarray(settings.probs_a)[:, None] * np.asarray(settings.probs_b)[None, :]
    if isinstance(budget, SwapBudget):
        mu_a, mu_b, _ = swap_pair_law(budget, p.t_acq_s, p.hardware.source_rate_hz,
                                      p.coincidence_window_s, p.accidental_model)
        mu = np.minimum(mu_a, mu_b)
        poisson = False
    else:
        r = rates if rates is not None else coincidence_rates(
            budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
            p.hardware.source_rate_hz, p.coincidence_window_s, p.accidental_model)
        mu = (r.true_hz + r.accidental_hz) * p.t_acq_s
        poisson = True
    mu = np.atleast_2d(mu)
    # a runs axis of length 1 stands for n_runs equal runs
    repeat = int(p.n_runs) if mu.shape[-1] == 1 else 1
    if scenario == QBER:
        wk = sum(w[i, j] for i, j in settings.key_pairs)
        return np.minimum(1.0, mu.sum(axis=-1) * repeat * wk)
    (a1, a2), (b1, b2) = settings.chsh_a, settings.chsh_b
    wmin = min(w[a1, b1], w[a1, b2], w[a2, b1], w[a2, b2])
    m = mu * wmin
    per_run = -np.expm1(-m) if poisson else np.minimum(1.0, m)
    with np.errstate(divide="ignore"):
        return np.exp(np.log(per_run).sum(axis=-1) * repeat)



class Reference(NamedTuple):
    """The ground end a referenced scenario tests every cell against (a station or the
    sub-satellite point): its id, ECEF position (3,) m, east-north-up basis (3, 3), hardware
    and noise, and geodetic position in degrees."""
    id: str
    position_m: np.ndarray
    enu: np.ndarray
    end: GroundEnd
    latitude_deg: float
    longitude_deg: float


def sun_backgrounds(p: ShadowParams, cell_up, ref=None):
    """(cells' background (n, 1) Hz, reference's background (1, 1) Hz or None) with
    ``p.background_model`` "sun" at the instant of ``p.sun_direction_ecef``; (None, None) with
    the constant model: every end keeps its ``background_rate_hz``."""
    if p.sun_direction_ecef is None:
        return None, None
    from ..physics.noise import sun_background_hz
    cells = sun_background_hz(cell_up, p.sun_direction_ecef, p.ground.background_rate_hz,
                              p.day_background_rate_hz)[:, None]
    return cells, None if ref is None else reference_sun_background(p, ref)


def reference_sun_background(p: ShadowParams, ref) -> np.ndarray:
    """The background (1, 1) Hz of a resolved reference under the Sun of
    ``p.sun_direction_ecef`` (its ``background_rate_hz`` at night)."""
    from ..physics.noise import sun_background_hz
    return np.atleast_2d(sun_background_hz(np.asarray(ref.enu)[2], p.sun_direction_ecef,
                                           ref.end.background_rate_hz,
                                           p.day_background_rate_hz))


def resolve_reference(reference, sat_pos, p: ShadowParams) -> Reference:
    """The :class:`Reference` of a :class:`~..earth.stations.GroundStation`, or of
    ``"subsatellite"`` (or None): the point below ``sat_pos`` with the grid's ground end."""
    if reference is None or (isinstance(reference, str) and reference == SUBSATELLITE):
        lat, lon, _ = ecef_to_geodetic(np.asarray(sat_pos, float))
        pos = geodetic_to_ecef(lat, lon, 0.0)
        return Reference(SUBSATELLITE, pos, enu_basis(lat, lon), p.ground,
                         float(np.degrees(lat)), float(np.degrees(lon)))
    if isinstance(reference, str):
        raise ValueError(f"reference {reference!r}: pass a GroundStation or {SUBSATELLITE!r}")
    st = reference
    lat, lon = np.radians(st.latitude_deg), np.radians(st.longitude_deg)
    return Reference(st.id, geodetic_to_ecef(lat, lon, st.height_m), enu_basis(lat, lon),
                     GroundEnd.from_station(st), float(st.latitude_deg), float(st.longitude_deg))


def run_offsets(p: ShadowParams):
    """Time offsets (s) from the shadow's instant: the instant itself, the first and the last
    run's centre."""
    return np.array([0.0, 0.5 * p.t_acq_s, (p.n_runs - 0.5) * p.t_acq_s])

