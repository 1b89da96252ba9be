"""Whole-Earth Bell shadows (physics contract §5, §6, §8).

A shadow is computed at one instant ``t`` for one satellite: every grid cell (see
:mod:`.grid`) from which the satellite is visible at ``t`` (elevation >= the cells' mask: the
*visibility shadow*) gets its own finite-statistics Monte Carlo, ``n_runs`` runs of
``t_acq_s`` drawn at count level (:func:`counts.sample_tables`, :func:`counts.sample_swap_tables`)
and a strict Bell test (:func:`bell.bell_test`); the cell is in the *Bell shadow* when the test
passes at ``n_sigma``.  Run ``k`` is centred at ``t + (k + 1/2) t_acq``: the satellite moves
between runs (straight ECEF line at its velocity, < 1 m off over 0.3 s) and every end's
transmittance is interpolated linearly between the first and the last run (exact to well
below 1e-6 relative for t_acq <= 10 ms).  All (satellite, cell) pairs of all satellites form
one flat batch, processed in chunks of at most ``max_elements`` table entries, so memory
stays bounded at any grid step.

Scenarios (:data:`SCENARIOS`); per-end transmittance and noise come from :mod:`.scenarios`
(contract §2, §3, §5), with the satellite end's noise from ``sat_background_hz`` /
``sat_dark_count_hz``:

``single_downlink``  A = satellite (local: ``kappa_sat``, dark counts only);
                     B = the cell (``downlink_transmittance``, background + dark counts).
``single_uplink``    A = the cell (local: ``kappa_gs``, dark counts only);
                     B = satellite (``uplink_transmittance``, satellite background + dark counts).
``double_downlink``  A = the reference station, B = the cell, both downlink ground ends.
``swap``             two single downlinks (satellite-reference, satellite-cell) joined by an
                     entanglement swap of success probability ``p_sw`` (counts.SwapBudget).
``qber``             the double downlink against the reference with the QKD settings
                     (:meth:`bell.Settings.qkd`): in the shadow where the QBER pooled over the
                     runs is defined and < ``qber_max`` (and, optionally, rests on at least
                     ``qber_min_key`` key-basis coincidences; default 1, the bare definition).
``qcs_precision``    clock-sync precision ``t_bin = N_min |v_rad| / (R eta_up c)`` <= target
                     (:func:`scenarios.qcs_time_bin_s`, eta_up the product of the single
                     uplink's two ends, the paper's eta_up), at ``t``.
``qcs_secure``       ``qcs_precision`` intersected with the single-uplink Bell shadow at 1 sigma.
``constellation``    see :func:`constellation_shadow`.

The reference of ``double_downlink`` / ``swap`` / ``qber`` is a named
:class:`~.stations.GroundStation` (its own telescope, efficiency, noise and mask) or
``"subsatellite"``: the sub-satellite point at ``t`` with the grid's ground parameters.

Figures of a :class:`Shadow`: ``shadow_area_m2``, ``visibility_area_m2``, their ratio
``fraction`` and ``edge_density`` (the passing fraction, by area, of the visible cells in the
outer annulus of the shadow: angular distance from the shadow's centroid between 0.8 and 1.0 of
the farthest shadow cell's; 1 for a solid shadow, lower where finite statistics thin the edge).
"""

from __future__ import annotations

import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from multiprocessing import get_context

import numpy as np

from . import channel, scenarios
from .bell import Settings, bell_test
from .counts import (SwapBudget, coincidence_rates, sample_swap_tables, sample_tables,
                     swap_pair_law)
from .geometry import WGS84_B_M, ecef_to_geodetic, enu_basis, geodetic_to_ecef, \
    line_of_sight_clear
from .grid import Grid, make_grid
from .noise import noise_rate_hz

SCENARIOS = ("single_downlink", "single_uplink", "double_downlink", "swap", "qber",
             "qcs_precision", "qcs_secure", "constellation")
#: Scenarios defined against a reference station.
REFERENCED = ("double_downlink", "swap", "qber", "constellation")
SUBSATELLITE = "subsatellite"


@dataclass(frozen=True)
class GroundEnd:
    """Receiving hardware and noise of a ground end (a grid cell or a station)."""

    telescope_radius_m: float = 0.60
    detector_efficiency: float = 0.5
    background_hz: float = 1e3
    dark_count_hz: float = 100.0
    elevation_mask_deg: float = 0.0

    @classmethod
    def from_station(cls, st) -> "GroundEnd":
        return cls(st.telescope_radius_m, st.detector_efficiency, st.background_rate_hz,
                   st.dark_count_rate_hz, st.elevation_mask_deg)


@dataclass(frozen=True)
class ShadowParams:
    """Everything a shadow depends on besides geometry; SI units.

    ``hardware``: satellite side and source (its ``r_gs_m``/``kappa_gs`` are replaced by each
    ground end's); ``ground``: the grid cells' :class:`GroundEnd`; ``sat_background_hz`` /
    ``sat_dark_count_hz``: noise at the satellite's receiving telescope / detectors.
    ``settings`` None: :meth:`Settings.chsh` (``qber`` always uses :meth:`Settings.qkd`).
    ``max_elements``: bound on table entries (cells x runs x table size) held at once.
    ``skip_below``: pairs whose chance of passing is provably below it are not sampled
    (:func:`pass_probability_bound`; they fail, with ``sampled`` False and S NaN).
    ``pairs_per_task``: the (satellite, cell) pairs of a snapshot are evaluated in tasks of
    about this many, each with its own generator spawned from the caller's, so a shadow does
    not depend on ``workers``, the number of processes the tasks run in (1: this one).
    """

    hardware: channel.Hardware = channel.Hardware()
    ground: GroundEnd = GroundEnd()
    sat_background_hz: float = 0.0
    sat_dark_count_hz: float = 100.0
    t_acq_s: float = 1e-3
    n_runs: int = 30
    n_sigma: float = 1.0
    tau_c_s: float = 1e-9
    accidental_model: str = "physical"
    settings: Settings | None = None
    p_sw: float = 0.9
    qber_max: float = 0.11
    qber_min_key: int = 1
    qcs_n_min: float = 30.0
    qcs_target_s: float = 1e-9
    atmosphere_margin_m: float = 100e3
    max_elements: int = 1 << 22
    skip_below: float = 1e-12
    pairs_per_task: int = 4096
    workers: int = 1

    def __post_init__(self):
        for name in ("t_acq_s", "tau_c_s", "qcs_target_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("sat_background_hz", "sat_dark_count_hz", "n_sigma", "qcs_n_min"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (0.0 <= self.p_sw <= 1.0):
            raise ValueError(f"p_sw must be in [0, 1], got {self.p_sw!r}")
        if int(self.n_runs) != self.n_runs or self.n_runs < 2:
            raise ValueError(f"n_runs must be a whole number >= 2, got {self.n_runs!r}")
        if self.max_elements < 1:
            raise ValueError("max_elements must be >= 1")
        for name in ("pairs_per_task", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be a whole number >= 1, got {v!r}")

    @property
    def bell_settings(self) -> Settings:
        return Settings.chsh() if self.settings is None else self.settings

    def with_(self, **kw) -> "ShadowParams":
        """A copy with fields replaced; ``background_hz``, ``dark_count_hz``,
        ``telescope_radius_m``, ``detector_efficiency``, ``elevation_mask_deg`` set the
        grid's :class:`GroundEnd`."""
        gkeys = {k: kw.pop(k) for k in list(kw) if k in GroundEnd.__dataclass_fields__}
        out = replace(self, **kw)
        if gkeys:
            out = replace(out, ground=replace(out.ground, **gkeys))
        return out

    @classmethod
    def from_config(cls, cfg: dict) -> "ShadowParams":
        """From a loaded project config: ``hardware``, ``station_defaults``, ``bell``,
        ``links`` and ``shadow`` sections."""
        from .links import hardware_from_config
        hw = hardware_from_config(cfg)
        sd = cfg["station_defaults"]
        hw = replace(hw, r_gs_m=sd["telescope_radius_m"], kappa_gs=sd["detector_efficiency"])
        b, s = cfg["bell"], cfg["shadow"]
        return cls(
            hardware=hw,
            ground=GroundEnd(sd["telescope_radius_m"], sd["detector_efficiency"],
                             sd["background_rate_hz"], sd["dark_count_rate_hz"],
                             sd["elevation_mask_deg"]),
            sat_background_hz=cfg["hardware"]["sat_background_rate_hz"],
            sat_dark_count_hz=cfg["hardware"]["sat_dark_count_rate_hz"],
            t_acq_s=b["t_acq_s"], n_runs=b["n_runs"], n_sigma=b["n_sigma"],
            tau_c_s=b["coincidence_window_s"], accidental_model=b["accidental_model"],
            settings=Settings.qkd() if b["key_settings"] else Settings.chsh(),
            p_sw=s.get("swap_probability", 0.9), qber_max=s.get("qber_max", 0.11),
            qber_min_key=int(s.get("qber_min_key_coincidences", 1)),
            qcs_n_min=s.get("qcs_n_min", 30.0), qcs_target_s=s.get("qcs_target_s", 1e-9),
            atmosphere_margin_m=cfg["links"]["atmosphere_margin_m"],
            max_elements=int(s.get("max_elements", 1 << 22)),
            skip_below=float(s.get("skip_below_probability", 1e-12)),
            pairs_per_task=int(s.get("pairs_per_task", 4096)),
            workers=int(s.get("workers", 1)))


# ------------------------------------------------------------------------ link budgets

def _geometry(sat_pos, sat_vel, g_pos, g_enu, dt_s):
    """Range (m), elevation (rad) and range rate (m/s), each (B, K), of satellites moving in a
    straight line ``sat_pos + sat_vel * dt_s[k]`` seen from ground points (B, 3)."""
    p = sat_pos[:, None, :] + sat_vel[:, None, :] * np.asarray(dt_s)[None, :, None]
    d = p - g_pos[:, None, :]
    rng_m = np.linalg.norm(d, axis=-1)
    u = d / rng_m[..., None]
    up = g_enu[:, 2, :]
    el = np.arcsin(np.clip(np.einsum("bkj,bj->bk", u, up), -1.0, 1.0))
    rr = np.einsum("bkj,bj->bk", u, sat_vel)
    return rng_m, el, rr


def _zenith(el, end: GroundEnd):
    """Zenith angle (rad) of a ground end, 90 deg (no link) below the end's elevation mask."""
    z = np.clip(0.5 * np.pi - el, 0.0, 0.5 * np.pi)
    return np.where(el >= np.radians(end.elevation_mask_deg), z, 0.5 * np.pi)


def _hw_of(hw: channel.Hardware, end: GroundEnd) -> channel.Hardware:
    """The hardware of a link to ground end ``end`` (its telescope and detector efficiency)."""
    if hw.r_gs_m == end.telescope_radius_m and hw.kappa_gs == end.detector_efficiency:
        return hw
    return replace(hw, r_gs_m=end.telescope_radius_m, kappa_gs=end.detector_efficiency)


def _per_run(x, n_runs):
    """(B, 2) values at the first and last run -> (B, n_runs), linear in between."""
    w = np.linspace(0.0, 1.0, n_runs)
    return x[:, :1] * (1.0 - w) + x[:, 1:2] * w


@dataclass
class _Ends:
    """Per-pair geometry at the first and last run (B, 2) and the range rate at ``t``."""
    cell_range_m: np.ndarray
    cell_zenith_rad: np.ndarray
    rr0: np.ndarray | None = None          # (B,) range rate at t, m/s
    ref_range_m: np.ndarray | None = None
    ref_zenith_rad: np.ndarray | None = None
    p_sw: np.ndarray | None = None         # (B,) swap probability (constellation routes)

    def take(self, idx):
        return _Ends(*(None if x is None else x[idx] for x in
                       (self.cell_range_m, self.cell_zenith_rad, self.rr0, self.ref_range_m,
                        self.ref_zenith_rad, self.p_sw)))

    def __len__(self):
        return self.cell_range_m.shape[0]


def _sat_local(p: ShadowParams):
    return p.hardware.kappa_sat, float(noise_rate_hz(p.sat_background_hz, p.sat_dark_count_hz,
                                                     receives=False))


def _sat_receive_noise(p: ShadowParams):
    return float(noise_rate_hz(p.sat_background_hz, p.sat_dark_count_hz, receives=True))


def _settings_of(scenario, p):
    return Settings.qkd() if scenario == "qber" else p.bell_settings


def _budget(scenario, p: ShadowParams, ends: _Ends, ref_end: GroundEnd | None):
    """The scenario's per-end transmittance and noise at the first and last run (B, 2), from
    :mod:`.scenarios`; the satellite's own noise (``sat_background_hz``,
    ``sat_dark_count_hz``) replaces the ground values at the satellite end.
    :func:`_budget_runs` spreads it over the runs."""
    g = p.ground
    hw = _hw_of(p.hardware, g)
    rc, zc = ends.cell_range_m, ends.cell_zenith_rad
    _, sat_local = _sat_local(p)
    if scenario == "single_downlink":
        b = scenarios.single_downlink(rc, zc, hw, g.background_hz, g.dark_count_hz)
        return b._replace(noise_a_hz=sat_local)
    if scenario in ("single_uplink", "qcs_precision", "qcs_secure"):
        b = scenarios.single_uplink(rc, zc, hw, p.sat_background_hz, g.dark_count_hz)
        return b._replace(noise_b_hz=_sat_receive_noise(p))
    rr, zr = ends.ref_range_m, ends.ref_zenith_rad
    hw_ref = _hw_of(p.hardware, ref_end)
    if scenario in ("double_downlink", "qber"):
        b = scenarios.double_downlink(rr, zr, rc, zc, hw, ref_end.background_hz, g.background_hz,
                                      ref_end.dark_count_hz, g.dark_count_hz)
        if hw_ref is not hw:
            b = b._replace(eta_a=scenarios.single_downlink(rr, zr, hw_ref).eta_b)
        return b
    if scenario in ("swap", "constellation"):
        p_sw = p.p_sw if ends.p_sw is None else np.asarray(ends.p_sw, float)[:, None]
        b = scenarios.swapped_downlinks(rr, zr, rc, zc, p_sw, hw, ref_end.background_hz,
                                        g.background_hz, ref_end.dark_count_hz, g.dark_count_hz)
        a = b.a._replace(noise_a_hz=sat_local)
        if hw_ref is not hw:
            a = a._replace(eta_b=scenarios.single_downlink(rr, zr, hw_ref).eta_b)
        return b._replace(a=a, b=b.b._replace(noise_a_hz=sat_local))
    raise ValueError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")


def _budget_runs(b, idx, n_runs):
    """Rows ``idx`` of a (B, 2) budget, every (B, 2) array spread linearly over the runs."""
    if isinstance(b, SwapBudget):
        p_sw = np.asarray(b.p_sw)
        return SwapBudget(_budget_runs(b.a, idx, n_runs), _budget_runs(b.b, idx, n_runs),
                          p_sw[idx] if p_sw.ndim == 2 else p_sw)

    def f(x):
        x = np.asarray(x)
        return _per_run(x[idx], n_runs) if x.ndim == 2 and x.shape[1] == 2 else x
    return type(b)(*(f(x) for x in b))


def _budget_upper(b):
    """A (B, 2) budget with every two-column array replaced by its row maximum (B, 1)."""
    if isinstance(b, SwapBudget):
        return SwapBudget(_budget_upper(b.a), _budget_upper(b.b), b.p_sw)

    def f(x):
        x = np.asarray(x)
        return x.max(axis=1, keepdims=True) if x.ndim == 2 and x.shape[1] == 2 else x
    return type(b)(*(f(x) for x in b))


def pass_probability_bound(scenario, p: ShadowParams, budget):
    """Upper bound (B,) on the probability that a pair's test can pass, from the mean counts.

    Bell tests pass only if every run has a coincidence in each CHSH setting pair; a run's
    chance of that is at most ``1 - exp(-mu)`` (Poisson counts) or ``min(1, mu)`` (swap:
    Markov), ``mu`` the smallest mean count of a CHSH setting pair.  ``qber`` needs one
    key-basis coincidence: at most ``min(1, sum of the mean key-basis counts)``.
    """
    settings = _settings_of(scenario, p)
    w = np.asarray(settings.probs_a)[:, None] * np.asarray(settings.probs_b)[None, :]
    if isinstance(budget, SwapBudget):
        mu_a, mu_b, _ = swap_pair_law(budget, p.t_acq_s, p.hardware.source_rate_hz, p.tau_c_s,
                                      p.accidental_model)
        mu = np.minimum(mu_a, mu_b)
        poisson = False
    else:
        r = coincidence_rates(budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
                              p.hardware.source_rate_hz, p.tau_c_s, p.accidental_model)
        mu = (r.true_hz + r.accidental_hz) * p.t_acq_s
        poisson = True
    mu = np.atleast_2d(mu)
    # a runs axis of length 1 stands for n_runs equal runs
    repeat = int(p.n_runs) if mu.shape[-1] == 1 else 1
    if scenario == "qber":
        wk = sum(w[i, j] for i, j in settings.key_pairs)
        return np.minimum(1.0, mu.sum(axis=-1) * repeat * wk)
    (a1, a2), (b1, b2) = settings.chsh_a, settings.chsh_b
    wmin = min(w[a1, b1], w[a1, b2], w[a2, b1], w[a2, b2])
    m = mu * wmin
    per_run = -np.expm1(-m) if poisson else np.minimum(1.0, m)
    with np.errstate(divide="ignore"):
        return np.exp(np.log(per_run).sum(axis=-1) * repeat)


def _test(rng, scenario, p: ShadowParams, budget):
    """Sample and test one chunk of per-run budgets; returns the BellTest (fields (B,))."""
    n = int(p.n_runs)
    settings = _settings_of(scenario, p)
    kw = dict(source_rate_hz=p.hardware.source_rate_hz, tau_c_s=p.tau_c_s,
              model=p.accidental_model, per_run=True)
    n_sigma = 1.0 if scenario == "qcs_secure" else p.n_sigma
    if isinstance(budget, SwapBudget):
        tab = sample_swap_tables(rng, budget, p.t_acq_s, n, settings, **kw)
        return bell_test(tab, settings, n_sigma, p.t_acq_s)
    # the test needs each setting pair's equal- and opposite-outcome counts only
    tab = sample_tables(rng, budget.eta_a, budget.eta_b, budget.noise_a_hz, budget.noise_b_hz,
                        p.t_acq_s, n, settings, pairs=True, **kw)
    return bell_test(tab, settings, n_sigma, p.t_acq_s, pairs=True)


def _sample_and_test(rng, scenario, p: ShadowParams, ends: _Ends, ref_end):
    """Prescreen (:func:`pass_probability_bound` < ``p.skip_below``: not sampled), then the
    Monte Carlo over the rest in chunks of at most ``p.max_elements`` table entries."""
    B = len(ends)
    out = {k: np.full(B, np.nan) for k in ("s_mean", "s_sigma", "qber", "coincidences_per_run")}
    out["n_undefined"] = np.full(B, -1, dtype=np.int64)
    out["n_key"] = np.zeros(B, dtype=np.int64)
    out["passed_test"] = np.zeros(B, dtype=bool)
    settings = _settings_of(scenario, p)
    chunk = max(1, int(p.max_elements) // (int(p.n_runs) * settings.n_a * settings.n_b * 4))
    b2 = _budget(scenario, p, ends, ref_end)
    n = int(p.n_runs)
    # every run's budget lies between the two (B, 2) ends and the mean counts rise with
    # each transmittance and noise rate, so the ends' maxima bound every run from above
    bound = pass_probability_bound(scenario, p, _budget_upper(b2))
    sampled = bound >= p.skip_below
    idx = np.flatnonzero(sampled)
    for lo in range(0, idx.size, chunk):
        sel = idx[lo:lo + chunk]
        t = _test(rng, scenario, p, _budget_runs(b2, sel, n))
        out["s_mean"][sel], out["s_sigma"][sel] = t.s_mean, t.sigma_s
        out["n_undefined"][sel], out["qber"][sel] = t.n_undefined, t.qber
        out["coincidences_per_run"][sel] = t.coincidences_per_run
        out["n_key"][sel] = t.n_key
        out["passed_test"][sel] = t.passed
    out["sampled"] = sampled
    out["pass_bound"] = bound
    return out


def qcs_precision_s(budget_at_t, range_rate_mps, p: ShadowParams):
    """Clock-sync precision ``t_bin`` (s) of single-uplink budgets: :func:`scenarios.qcs_time_bin_s`
    with the paper's eta_up (the product of both ends' transmittances)."""
    eta = np.asarray(budget_at_t.eta_a, float) * np.asarray(budget_at_t.eta_b, float)
    with np.errstate(over="ignore"):  # eta ~ 1e-300 near the horizon: t_bin = inf
        return scenarios.qcs_time_bin_s(range_rate_mps, eta, p.qcs_n_min,
                                        p.hardware.source_rate_hz)


# ------------------------------------------------------------------------ results

@dataclass
class Shadow:
    """One shadow at one instant; per-cell arrays are over ``cells`` (the visible cells).

    ``s_mean``, ``s_sigma`` (NaN where undefined), ``n_undefined`` runs without S, ``qber``
    (pooled, NaN where no key-basis coincidence or no key settings), ``coincidences_per_run``,
    ``passed`` the scenario's verdict (the Bell test, or QBER / precision), ``t_bin_s`` for the
    QCS scenarios, ``sampled`` False where the cell was not sampled because it provably could
    not pass (``ShadowParams.skip_below``).  ``reference``: (id, latitude_deg, longitude_deg) or None.
    """

    scenario: str
    satellite_ids: list
    unix_ns: int
    grid: Grid
    cells: np.ndarray
    s_mean: np.ndarray
    s_sigma: np.ndarray
    n_undefined: np.ndarray
    qber: np.ndarray
    coincidences_per_run: np.ndarray
    passed: np.ndarray
    params: ShadowParams
    subsatellite_deg: tuple
    reference: tuple | None = None
    t_bin_s: np.ndarray | None = None
    sampled: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    @property
    def latitude_deg(self):
        return self.grid.latitude_deg[self.cells]

    @property
    def longitude_deg(self):
        return self.grid.longitude_deg[self.cells]

    @property
    def cell_area_m2(self):
        return self.grid.area_m2[self.cells]

    @property
    def visibility_area_m2(self) -> float:
        return float(self.cell_area_m2.sum())

    @property
    def shadow_area_m2(self) -> float:
        return float(self.cell_area_m2[self.passed].sum())

    @property
    def fraction(self) -> float:
        """Shadow area / visibility-shadow area (NaN when nothing is visible)."""
        v = self.visibility_area_m2
        return self.shadow_area_m2 / v if v > 0 else float("nan")

    def centroid_deg(self) -> tuple:
        """Area-weighted centroid (latitude_deg, longitude_deg) of the shadow (NaN if empty)."""
        c = self.cells[self.passed]
        if c.size == 0:
            return (float("nan"), float("nan"))
        m = (self.grid.unit[c] * self.grid.area_m2[c, None]).sum(axis=0)
        lat, lon, _ = ecef_to_geodetic(m / np.linalg.norm(m) * 6371e3)
        return (float(np.degrees(lat)), float(np.degrees(lon)))

    @property
    def edge_density(self) -> float:
        """Passing area fraction of the visible cells in the shadow's outer annulus (module doc);
        NaN for a constellation shadow (several patches: see each of
        ``extra['satellite_shadows']``)."""
        c = self.cells[self.passed]
        if c.size == 0 or self.scenario == "constellation":
            return float("nan")
        m = (self.grid.unit[c] * self.grid.area_m2[c, None]).sum(axis=0)
        m /= np.linalg.norm(m)
        ang = np.arccos(np.clip(self.grid.unit[self.cells] @ m, -1.0, 1.0))
        r_max = ang[self.passed].max()
        band = (ang >= 0.8 * r_max) & (ang <= r_max)
        a = self.cell_area_m2
        tot = a[band].sum()
        return float(a[band & self.passed].sum() / tot) if tot > 0 else float("nan")

    def summary(self) -> dict:
        return {"scenario": self.scenario, "satellites": list(self.satellite_ids),
                "shadow_area_km2": self.shadow_area_m2 / 1e6,
                "visibility_area_km2": self.visibility_area_m2 / 1e6,
                "fraction": self.fraction, "edge_density": self.edge_density}


# ------------------------------------------------------------------------ visibility

def max_central_angle_rad(altitude_m, elevation_mask_deg=0.0):
    """Largest geocentric angle between a ground point and the sub-satellite point from which
    a satellite at ``altitude_m`` is seen at elevation >= mask (sphere of radius WGS84 b:
    an upper bound on the ellipsoid), plus 0.5 deg of margin."""
    el = np.radians(elevation_mask_deg)
    r = WGS84_B_M
    return np.arccos(np.clip(r * np.cos(el) / (r + np.asarray(altitude_m, float)), -1, 1)) - el \
        + np.radians(0.5)


def visible_cells(grid: Grid, sat_pos, mask_deg=0.0):
    """Indices of the cells of ``grid`` from which a satellite at ECEF ``sat_pos`` (3,) m is
    at elevation >= ``mask_deg``, and those elevations (rad)."""
    sat_pos = np.asarray(sat_pos, float)
    _, _, alt = ecef_to_geodetic(sat_pos)
    s = sat_pos / np.linalg.norm(sat_pos)
    cand = np.flatnonzero(grid.unit @ s >= np.cos(max_central_angle_rad(alt, mask_deg)))
    d = sat_pos[None, :] - grid.position_m[cand]
    lat = np.radians(grid.latitude_deg[cand])
    lon = np.radians(grid.longitude_deg[cand])
    up = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)
    el = np.arcsin(np.clip(np.sum(d * up, axis=-1) / np.linalg.norm(d, axis=-1), -1, 1))
    keep = el >= np.radians(mask_deg)
    return cand[keep], el[keep]


# ------------------------------------------------------------------------ the engine

def _resolve_reference(reference, sat_pos, p: ShadowParams):
    """(id, position (3,), enu (3,3), GroundEnd, lat_deg, lon_deg) of a reference."""
    if reference is None or (isinstance(reference, str) and reference == SUBSATELLITE):
        lat, lon, _ = ecef_to_geodetic(np.asarray(sat_pos, float))
        pos = geodetic_to_ecef(lat, lon, 0.0)
        return (SUBSATELLITE, pos, enu_basis(lat, lon), p.ground,
                float(np.degrees(lat)), float(np.degrees(lon)))
    if isinstance(reference, str):
        raise ValueError(f"reference {reference!r}: pass a GroundStation or {SUBSATELLITE!r}")
    st = reference
    lat, lon = np.radians(st.latitude_deg), np.radians(st.longitude_deg)
    return (st.id, geodetic_to_ecef(lat, lon, st.height_m), enu_basis(lat, lon),
            GroundEnd.from_station(st), float(st.latitude_deg), float(st.longitude_deg))


def _run_offsets(p: ShadowParams):
    return np.array([0.0, 0.5 * p.t_acq_s, (p.n_runs - 0.5) * p.t_acq_s])


def _evaluate_pairs(rng, scenario, p, sat_pos, sat_vel, cell_pos, cell_lat_deg, cell_lon_deg,
                    ref=None, ref_index=None):
    """Monte Carlo over a flat batch of (satellite, ground point) pairs, chunked.

    ``sat_pos``/``sat_vel`` (B, 3); ``cell_*`` (B, ...); ``ref``: list of resolved references
    and ``ref_index`` (B,) which one each pair uses.  Returns a dict of (B,) arrays.
    """
    B = sat_pos.shape[0]
    dts = _run_offsets(p)
    needs_ref = scenario in REFERENCED
    c_rng, c_zen = np.zeros((B, 2)), np.zeros((B, 2))
    rr0 = np.zeros(B)
    r_rng = np.zeros((B, 2)) if needs_ref else None
    r_zen = np.zeros((B, 2)) if needs_ref else None
    ref_end = None
    if needs_ref:
        if len({r[3] for r in ref}) > 1:
            raise ValueError("references with different ground hardware in one batch")
        ref_end = ref[0][3]
    step = 1 << 15
    for lo in range(0, B, step):
        sl = slice(lo, min(B, lo + step))
        enu = enu_basis(np.radians(cell_lat_deg[sl]), np.radians(cell_lon_deg[sl]))
        rng_m, el, rr = _geometry(sat_pos[sl], sat_vel[sl], cell_pos[sl], enu, dts)
        c_rng[sl], c_zen[sl] = rng_m[:, 1:], _zenith(el[:, 1:], p.ground)
        rr0[sl] = rr[:, 0]
        if needs_ref:
            ri = ref_index[sl]
            for k in np.unique(ri):
                sel = np.flatnonzero(ri == k) + lo
                _, rpos, renu, rend, _, _ = ref[k]
                m = sel.size
                g_rng, g_el, _ = _geometry(sat_pos[sel], sat_vel[sel],
                                           np.broadcast_to(rpos, (m, 3)),
                                           np.broadcast_to(renu, (m, 3, 3)), dts[1:])
                r_rng[sel], r_zen[sel] = g_rng, _zenith(g_el, rend)
    ends = _Ends(c_rng, c_zen, rr0, r_rng, r_zen)
    out = _sample_and_test(rng, scenario, p, ends, ref_end)
    passed = out["passed_test"]
    out["t_bin_s"] = np.full(B, np.nan)
    if scenario == "qber":
        with np.errstate(invalid="ignore"):
            passed = np.isfinite(out["qber"]) & (out["qber"] < p.qber_max) \
                & (out["n_key"] >= p.qber_min_key)
    if scenario in ("qcs_precision", "qcs_secure"):
        first = _Ends(c_rng[:, :1], c_zen[:, :1])
        tb = qcs_precision_s(_budget("single_uplink", p, first, None), rr0[:, None], p)[:, 0]
        out["t_bin_s"] = tb
        precise = scenarios.qcs_precision_mask(tb, p.qcs_target_s)
        passed = precise if scenario == "qcs_precision" else precise & passed
    out["passed"] = passed
    return out


_POOLS = {}


def _pool(workers):
    """A process pool of ``workers`` (started once, with the spawn method: workers import only
    this package's core, never the caller's ROS state)."""
    ex = _POOLS.get(workers)
    if ex is None:
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                 initializer=_worker_init, initargs=(os.getpid(),))
        _POOLS[workers] = ex
    return ex


def _worker_init(parent_pid):
    """In a pool worker: die with the process that started the pool, even if it is killed."""
    if sys.platform.startswith("linux"):
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)


def _evaluate_task(args):
    return _evaluate_pairs(*args)


def _evaluate_in_tasks(rng, scenario, p, sat_pos, sat_vel, cell_pos, cell_lat_deg,
                       cell_lon_deg, ref=None, ref_index=None):
    """:func:`_evaluate_pairs` in tasks of about ``p.pairs_per_task`` pairs, each with its own
    generator spawned from ``rng``, run in ``p.workers`` processes; same result for any
    number of workers.  Task ``k`` of ``n`` takes every ``n``-th pair from the ``k``-th, so
    every task holds a like share of each satellite's costly and cheap cells; the number of
    tasks is even, so two workers share them evenly."""
    n = sat_pos.shape[0]
    n_tasks = max(1, -(-n // int(p.pairs_per_task)))
    n_tasks += n_tasks % 2 if n > n_tasks else 0
    rngs = rng.spawn(n_tasks)
    take = [slice(k, None, n_tasks) for k in range(n_tasks)]
    c = np.ascontiguousarray
    tasks = [(rngs[k], scenario, p, c(sat_pos[sl]), c(sat_vel[sl]), c(cell_pos[sl]),
              c(cell_lat_deg[sl]), c(cell_lon_deg[sl]), ref,
              None if ref_index is None else c(ref_index[sl]))
             for k, sl in enumerate(take)]
    if int(p.workers) > 1 and n_tasks > 1:
        try:
            results = _run_tasks(tasks, int(p.workers))
        except BrokenProcessPool as e:
            _POOLS.pop(int(p.workers) - 1, None)
            raise RuntimeError(f"a shadow worker process died ({e}); the pool is restarted "
                               "on the next call") from e
    else:
        results = [_evaluate_task(t) for t in tasks]
    out = {}
    for key, first in results[0].items():
        arr = np.empty((n,) + first.shape[1:], dtype=first.dtype)
        for sl, r in zip(take, results):
            arr[sl] = r[key]
        out[key] = arr
    return out


def _run_tasks(tasks, workers):
    """Results of ``tasks`` in order: ``workers - 1`` pool processes take tasks from the end
    while this process works through them from the start, until they meet."""
    pool = _pool(workers - 1)
    out = [None] * len(tasks)
    pending = {}
    lo, hi = 0, len(tasks) - 1
    while lo <= hi:
        if len(pending) < 2 * (workers - 1):
            pending[pool.submit(_evaluate_task, tasks[hi])] = hi
            hi -= 1
            continue
        out[lo] = _evaluate_task(tasks[lo])
        lo += 1
        for f in [f for f in pending if f.done()]:
            out[pending.pop(f)] = f.result()
    for f, k in pending.items():
        out[k] = f.result()
    return out


def compute_shadows(rng, scenario, satellite_ids, sat_pos, sat_vel, unix_ns, grid: Grid,
                    params: ShadowParams = ShadowParams(), reference=SUBSATELLITE):
    """Shadows of ``scenario`` for every satellite at one instant: a list of :class:`Shadow`.

    ``sat_pos`` / ``sat_vel``: (n_sat, 3) ECEF m and m/s at ``unix_ns``; ``reference``: a
    :class:`~.stations.GroundStation` or ``"subsatellite"`` (referenced scenarios only).
    Every random draw comes from ``rng``.  ``"constellation"``: see :func:`constellation_shadow`.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    sat_pos = np.asarray(sat_pos, float).reshape(-1, 3)
    sat_vel = np.asarray(sat_vel, float).reshape(-1, 3)
    if len(satellite_ids) != sat_pos.shape[0] or sat_vel.shape != sat_pos.shape:
        raise ValueError("satellite_ids, sat_pos (n, 3) and sat_vel (n, 3) must agree")
    if not (np.isfinite(sat_pos).all() and np.isfinite(sat_vel).all()):
        raise ValueError("sat_pos / sat_vel contain non-finite values")
    if not satellite_ids:
        return []
    if scenario == "constellation":
        return [constellation_shadow(rng, satellite_ids, sat_pos, sat_vel, unix_ns, grid,
                                     params, reference)]
    per_sat = [visible_cells(grid, sat_pos[k], params.ground.elevation_mask_deg)[0]
               for k in range(len(satellite_ids))]
    sizes = [c.size for c in per_sat]
    sat_idx = np.repeat(np.arange(len(satellite_ids)), sizes)
    cells = np.concatenate(per_sat) if per_sat else np.zeros(0, int)
    refs, ref_index = None, None
    if scenario in REFERENCED:
        refs = [_resolve_reference(reference, sat_pos[k], params) for k in range(len(sizes))]
        if not isinstance(reference, str):
            refs = [refs[0]] * len(sizes)
        ref_index = sat_idx
    res = _evaluate_in_tasks(rng, scenario, params, sat_pos[sat_idx], sat_vel[sat_idx],
                             grid.position_m[cells], grid.latitude_deg[cells],
                             grid.longitude_deg[cells], refs, ref_index)
    out = []
    lo = 0
    for k, sid in enumerate(satellite_ids):
        sl = slice(lo, lo + sizes[k])
        lo += sizes[k]
        lat, lon, _ = ecef_to_geodetic(sat_pos[k])
        ref = None if refs is None else (refs[k][0], refs[k][4], refs[k][5])
        out.append(Shadow(scenario, [sid], int(unix_ns), grid, per_sat[k],
                          res["s_mean"][sl], res["s_sigma"][sl], res["n_undefined"][sl],
                          res["qber"][sl], res["coincidences_per_run"][sl], res["passed"][sl],
                          params, (float(np.degrees(lat)), float(np.degrees(lon))), ref,
                          res["t_bin_s"][sl] if scenario.startswith("qcs") else None,
                          res["sampled"][sl]))
    return out


def compute_shadow(rng, scenario, satellite_id, sat_pos, sat_vel, unix_ns, grid,
                   params: ShadowParams = ShadowParams(), reference=SUBSATELLITE) -> Shadow:
    """One satellite's shadow (see :func:`compute_shadows`)."""
    return compute_shadows(rng, scenario, [satellite_id], sat_pos, sat_vel, unix_ns, grid,
                           params, reference)[0]


# ------------------------------------------------------------------------ constellation

def space_link_graph(sat_pos, margin_m=100e3, max_range_m=np.inf):
    """Adjacency (n, n) bool of visible space-space links: line of sight clearing the Earth plus
    ``margin_m`` (:func:`geometry.line_of_sight_clear`) and range <= ``max_range_m``."""
    p = np.asarray(sat_pos, float).reshape(-1, 3)
    n = p.shape[0]
    adj = line_of_sight_clear(p[:, None, :], p[None, :, :], margin_m)
    adj &= np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1) <= max_range_m
    adj[np.arange(n), np.arange(n)] = False
    return adj


def hop_counts(adjacency) -> np.ndarray:
    """Fewest space-space links between every two satellites (n, n) int; -1 if not joined."""
    adj = np.asarray(adjacency, bool)
    n = adj.shape[0]
    hops = np.full((n, n), -1, dtype=np.int64)
    for s in range(n):
        hops[s, s] = 0
        frontier = np.zeros(n, bool)
        frontier[s] = True
        d = 0
        seen = frontier.copy()
        while frontier.any():
            d += 1
            nxt = adj[frontier].any(axis=0) & ~seen
            hops[s, nxt] = d
            seen |= nxt
            frontier = nxt
    return hops


def connect(in_shadow_a, in_shadow_b, hops):
    """Best satellite route between ground point A and each ground point B.

    ``in_shadow_a`` (n_sat,) bool: A lies in satellite i's (single-downlink) shadow;
    ``in_shadow_b`` (n_sat, m) bool likewise for m points B; ``hops`` from :func:`hop_counts`.
    Returns ``(n_hops, sat_a, sat_b)``, each (m,) int: the fewest space-space links of a route
    (-1: not connected) and the satellites serving A and B on it.  A route with ``h`` links
    needs ``h + 1`` swaps (one at every satellite on it).
    """
    a = np.asarray(in_shadow_a, bool)
    b = np.asarray(in_shadow_b, bool)
    h = np.where(hops >= 0, hops, np.iinfo(np.int64).max // 2)  # (n, n)
    big = np.iinfo(np.int64).max // 2
    cost = np.where(a[:, None, None] & b[None, :, :], h[:, :, None], big)  # (i, j, m)
    flat = cost.reshape(-1, cost.shape[-1])
    best = flat.argmin(axis=0)
    n_hops = flat[best, np.arange(flat.shape[1])]
    n = a.size
    sat_a, sat_b = best // n, best % n
    ok = n_hops < big
    return (np.where(ok, n_hops, -1), np.where(ok, sat_a, -1), np.where(ok, sat_b, -1))


def constellation_shadow(rng, satellite_ids, sat_pos, sat_vel, unix_ns, grid, params, reference,
                         adjacency=None) -> Shadow:
    """The constellation's shadow against a reference (contract §5.5, §6).

    1. every satellite's single-downlink shadow, and the same test at the reference;
    2. space-space graph (:func:`space_link_graph` with ``params.atmosphere_margin_m``, or
       ``adjacency``), a cell connects to the reference when each lies in the shadow of some
       satellite and those satellites are joined (:func:`connect`, fewest links);
    3. the connected cells then need a passing swap test over that route: the two downlinks
       (reference via its satellite, cell via its), swapped with ``p_sw ** (hops + 1)``
       (one swap per satellite on the route; space-space entanglement taken as deterministic
       and ideal, as in the paper).
    The visibility shadow is the union of every satellite's; ``extra['hops']`` per cell.
    """
    sat_pos = np.asarray(sat_pos, float).reshape(-1, 3)
    sat_vel = np.asarray(sat_vel, float).reshape(-1, 3)
    n_sat = sat_pos.shape[0]
    singles = compute_shadows(rng, "single_downlink", satellite_ids, sat_pos, sat_vel, unix_ns,
                              grid, params)
    union = np.unique(np.concatenate([s.cells for s in singles]))
    member = np.zeros((n_sat, union.size), bool)
    for k, s in enumerate(singles):
        member[k, np.searchsorted(union, s.cells[s.passed])] = True
    refr = _resolve_reference(reference if not isinstance(reference, str) else reference,
                              sat_pos[0], params)
    # single-downlink test at the reference, against every satellite
    rp = np.broadcast_to(refr[1], (n_sat, 3))
    rlat = np.full(n_sat, refr[4])
    rlon = np.full(n_sat, refr[5])
    pr = params.with_(**{k: getattr(refr[3], k) for k in GroundEnd.__dataclass_fields__})
    rres = _evaluate_pairs(rng, "single_downlink", pr, sat_pos, sat_vel, rp, rlat, rlon)
    ref_in = rres["passed"]
    adj = space_link_graph(sat_pos, params.atmosphere_margin_m) if adjacency is None \
        else np.asarray(adjacency, bool)
    n_hops, sa, sb = connect(ref_in, member, hop_counts(adj))
    ok = n_hops >= 0
    passed = np.zeros(union.size, bool)
    s_mean = np.full(union.size, np.nan)
    s_sigma = np.full(union.size, np.nan)
    n_undef = np.zeros(union.size, np.int64)
    cpr = np.zeros(union.size)
    if ok.any():
        idx = np.flatnonzero(ok)
        cells = union[idx]
        p_sw = params.p_sw ** (n_hops[idx] + 1).astype(float)
        # the swap needs the reference's downlink from sat_a and the cell's from sat_b: evaluate
        # the cell end with sat_b's state and the reference end with sat_a's.
        res = _swap_routes(rng, params, sat_pos, sat_vel, sa[idx], sb[idx], cells, grid, refr,
                           p_sw)
        passed[idx] = res["passed"]
        s_mean[idx], s_sigma[idx] = res["s_mean"], res["s_sigma"]
        n_undef[idx], cpr[idx] = res["n_undefined"], res["coincidences_per_run"]
    return Shadow("constellation", list(satellite_ids), int(unix_ns), grid, union, s_mean,
                  s_sigma, n_undef, np.full(union.size, np.nan), cpr, passed, params,
                  (float("nan"), float("nan")), (refr[0], refr[4], refr[5]),
                  extra={"hops": n_hops, "reference_in_shadow_of": ref_in,
                         "satellite_shadows": singles})


def _swap_routes(rng, p, sat_pos, sat_vel, sat_a, sat_b, cells, grid, refr, p_sw):
    """Swap tests where the reference's downlink comes from ``sat_a`` and the cell's from
    ``sat_b`` (per pair), with per-pair ``p_sw``."""
    dts = _run_offsets(p)[1:]
    _, rpos, renu, rend, _, _ = refr
    m = cells.size
    r_rng, r_el, _ = _geometry(sat_pos[sat_a], sat_vel[sat_a], np.broadcast_to(rpos, (m, 3)),
                               np.broadcast_to(renu, (m, 3, 3)), dts)
    c_rng, c_el, _ = _geometry(sat_pos[sat_b], sat_vel[sat_b], grid.position_m[cells],
                               grid.enu(cells), dts)
    ends = _Ends(c_rng, _zenith(c_el, p.ground), None, r_rng, _zenith(r_el, rend),
                 np.asarray(p_sw, float))
    out = _sample_and_test(rng, "swap", p, ends, rend)
    out["passed"] = out["passed_test"]
    return out


# ------------------------------------------------------------------------ station time series

def pair_series(rng, scenario, sat_pos, sat_vel, station_b, params: ShadowParams = ShadowParams(),
                station_a=None):
    """Bell test of one satellite with a station (pair) at every instant of a series.

    ``sat_pos`` / ``sat_vel`` (n_t, 3): the satellite at each instant (e.g.
    ``Constellation.at(times)`` for one satellite); ``station_b``: the station whose link
    varies; ``station_a``: the reference of referenced scenarios.  Returns a dict of (n_t,)
    arrays: ``visible``, ``s_mean``, ``s_sigma``, ``margin`` (``s_mean - n_sigma s_sigma``),
    ``qber`` (with the QKD settings for ``"qber"``), ``passed``, ``n_undefined``.
    """
    sat_pos = np.asarray(sat_pos, float).reshape(-1, 3)
    sat_vel = np.asarray(sat_vel, float).reshape(-1, 3)
    nt = sat_pos.shape[0]
    b_end = GroundEnd.from_station(station_b)
    pb = params.with_(**{k: getattr(b_end, k) for k in GroundEnd.__dataclass_fields__})
    lat, lon = np.radians(station_b.latitude_deg), np.radians(station_b.longitude_deg)
    bpos = geodetic_to_ecef(lat, lon, station_b.height_m)
    refs, ri = None, None
    if scenario in REFERENCED:
        if station_a is None:
            raise ValueError(f"{scenario}: give station_a (the reference station)")
        refs = [_resolve_reference(station_a, sat_pos[0], pb)]
        ri = np.zeros(nt, int)
    res = _evaluate_pairs(rng, scenario, pb, sat_pos, sat_vel, np.broadcast_to(bpos, (nt, 3)),
                          np.full(nt, station_b.latitude_deg), np.full(nt, station_b.longitude_deg),
                          refs, ri)
    enu = enu_basis(lat, lon)
    _, el, _ = _geometry(sat_pos, sat_vel, np.broadcast_to(bpos, (nt, 3)),
                         np.broadcast_to(enu, (nt, 3, 3)), np.zeros(1))
    visible = el[:, 0] >= np.radians(station_b.elevation_mask_deg)
    if refs is not None:
        _, _, _, aend, _, _ = refs[0]
        _, ael, _ = _geometry(sat_pos, sat_vel, np.broadcast_to(refs[0][1], (nt, 3)),
                              np.broadcast_to(refs[0][2], (nt, 3, 3)), np.zeros(1))
        visible &= ael[:, 0] >= np.radians(aend.elevation_mask_deg)
    n_sigma = 1.0 if scenario == "qcs_secure" else params.n_sigma
    res["margin"] = res["s_mean"] - n_sigma * res["s_sigma"]
    res["visible"] = visible
    return res


def shadow_instant_seed(seed: int, unix_ns: int, stream: int = 0) -> np.random.Generator:
    """The generator of the shadow at ``unix_ns``: same config seed, same instant -> same draws,
    whatever order shadows are computed in."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0x5AD0, int(stream),
                                                         int(unix_ns) // 1_000_000]))


def grid_from_config(cfg: dict) -> Grid:
    s = cfg["shadow"]
    return make_grid(s["grid_step_deg"], s["grid_kind"])
