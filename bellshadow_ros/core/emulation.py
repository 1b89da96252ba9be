"""The link emulator's per-window logic, without ROS: link plan, window schedule, RNG, budgets.

Everything the ``link_emulator``, ``coincidence`` and ``bell_test`` nodes decide about a window is
computed here, so that a batch run (or a test) reproduces any window of the live graph on its own:

* :func:`window_rng` derives each window's generator from ``(seed, stable_hash(link_id),
  window_index, stream)`` -- never from a shared stream, so the result of window k does not
  depend on which windows were emulated before it, by which process, or after a restart.
* :class:`WindowSchedule`: window k covers sim time ``[epoch + k t_acq, epoch + (k+1) t_acq)``
  (integer nanoseconds since the Unix epoch).  With ``test_period_s > 0`` only the first
  ``n_runs`` windows of every test period are emulated (one Bell test per period); with 0 every
  window is (continuous acquisition).
* :func:`plan_links`: which links a share of satellites emulates, their scenario and mode.
* :func:`interpolate_sample` / :func:`window_budget`: the link state of a window from the two
  geometry samples around its start (linear in time), turned into per-end transmittances and
  noise with :mod:`channel` and :mod:`noise`.
* :func:`count_window`, :func:`click_window`, :func:`coincide_window`: one window at count or
  click level, with :mod:`counts`, :mod:`clicks` and :mod:`coincidence` doing the physics.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from . import channel, noise
from .bell import Settings
from .clicks import PS_PER_S, simulate_window, light_time_offset_ps
from .coincidence import find_coincidences
from .counts import (LinkBudget, SwapBudget, cell_means, coincidence_rates,
                     sample_swap_tables)

#: RNG streams of one window: emission (emulator), coincidence search (multi-click outcomes).
STREAM_EMIT = 0
STREAM_COINCIDE = 1

SCENARIOS = ("single_downlink", "single_uplink", "double_downlink", "swap")
MODE_COUNT = "count"
MODE_CLICK = "click"

#: The satellite's analyser angles (party A of a single link), degrees.
SATELLITE_SETTING_ANGLES_DEG = (0.0, 45.0)
#: Angles that make up the CHSH pairs and the key basis, degrees.
CHSH_A_DEG = (0.0, 45.0)
CHSH_B_DEG = (-22.5, 22.5)
KEY_DEG = (0.0, 45.0)

NS_PER_S = 1_000_000_000


def stable_hash(text: str) -> int:
    """A 64-bit hash of ``text`` that is the same in every process and Python version."""
    return int.from_bytes(hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest(), "little")


def window_rng(seed: int, link_id: str, window_index: int, stream: int = STREAM_EMIT):
    """The generator of one window of one link: ``default_rng([seed, hash(link_id), k, stream])``."""
    if window_index < 0:
        raise ValueError(f"window_index must be >= 0, got {window_index}")
    return np.random.default_rng([int(seed), stable_hash(link_id), int(window_index), int(stream)])


# ----------------------------------------------------------------------------- schedule
@dataclass(frozen=True)
class WindowSchedule:
    """Acquisition windows on sim time, integer nanoseconds since the Unix epoch.

    ``period_windows`` is the number of windows per test period (0: continuous); the first
    ``n_runs`` windows of each period are active.
    """

    epoch_ns: int
    t_acq_ns: int
    n_runs: int
    period_windows: int = 0

    @classmethod
    def from_config(cls, cfg: dict, epoch_ns: int) -> "WindowSchedule":
        bell, le = cfg["bell"], cfg["link_emulator"]
        t_acq_ns = int(round(bell["t_acq_s"] * NS_PER_S))
        period = le["test_period_s"]
        if period > 0:
            pw = int(round(period * NS_PER_S / t_acq_ns))
            if pw < bell["n_runs"]:
                raise ValueError(f"link_emulator.test_period_s: {period:g} s is shorter than "
                                 f"bell.n_runs * bell.t_acq_s = {bell['n_runs'] * bell['t_acq_s']:g} s")
        else:
            pw = 0
        return cls(int(epoch_ns), t_acq_ns, int(bell["n_runs"]), pw)

    @property
    def t_acq_s(self) -> float:
        return self.t_acq_ns / NS_PER_S

    def start_ns(self, k: int) -> int:
        return self.epoch_ns + int(k) * self.t_acq_ns

    def end_ns(self, k: int) -> int:
        return self.epoch_ns + (int(k) + 1) * self.t_acq_ns

    def index_of(self, t_ns: int) -> int:
        """Index of the window that holds ``t_ns`` (may be negative before the epoch)."""
        return (int(t_ns) - self.epoch_ns) // self.t_acq_ns

    def is_active(self, k: int) -> bool:
        return k >= 0 and (self.period_windows == 0 or k % self.period_windows < self.n_runs)

    def test_index(self, k: int) -> int:
        """The Bell test a window belongs to (continuous: consecutive blocks of n_runs)."""
        return k // (self.period_windows or self.n_runs)

    def next_active(self, k: int) -> int:
        """The first active window index > ``k``."""
        k = max(int(k) + 1, 0)
        if self.period_windows == 0 or k % self.period_windows < self.n_runs:
            return k
        return (k // self.period_windows + 1) * self.period_windows

    def due(self, after_k: int, until_ns: int, limit: int | None = None) -> list:
        """Active windows after ``after_k`` that have ended by ``until_ns`` (at most ``limit``)."""
        out = []
        k = self.next_active(after_k)
        while self.end_ns(k) <= until_ns and (limit is None or len(out) < limit):
            out.append(k)
            k = self.next_active(k)
        return out


# ----------------------------------------------------------------------------- link plan
@dataclass(frozen=True)
class LinkSpec:
    """One emulated link: id, scenario, satellite, its ground station(s), mode, hardware ends.

    Ends: single links ``a`` = the satellite, ``b`` = the station (the ``<sat>__<station>``
    geometry link); double downlink and swap ``a`` = first station, ``b`` = second, id
    ``<sat>__<station_a>__<station_b>``.  ``hardware_ends`` are published by real hardware
    (stations marked ``hardware_in_the_loop``): the emulator never emulates them.
    """

    link_id: str
    scenario: str
    satellite: str
    stations: tuple
    mode: str
    hardware_ends: tuple = ()

    @property
    def ground_links(self) -> tuple:
        """Ids of the geometry links this link needs (satellite to each station)."""
        return tuple(f"{self.satellite}__{s}" for s in self.stations)

    @property
    def end_ids(self) -> tuple:
        if len(self.stations) == 1:
            return (self.satellite, self.stations[0])
        return tuple(self.stations)

    @property
    def emulated_ends(self) -> tuple:
        return tuple(e for e in ("a", "b") if e not in self.hardware_ends)


def parse_pairs(pairs, key: str) -> list:
    """``['a:b', ...]`` to ``[('a', 'b'), ...]``; ValueError naming ``key`` otherwise."""
    out = []
    for i, p in enumerate(pairs):
        parts = p.split(":")
        if len(parts) != 2 or not all(parts) or parts[0] == parts[1]:
            raise ValueError(f"{key}[{i}]: {p!r} must be two different station ids 'a:b'")
        out.append((parts[0], parts[1]))
    return out


def plan_links(le_cfg: dict, satellites, stations) -> list:
    """Every link the emulator share ``le_cfg`` (section ``link_emulator``) emulates.

    ``satellites``: satellite ids seen in the geometry; ``stations``: :class:`GroundStation` s.
    Single links (``scenario`` single_downlink / single_uplink) join every satellite of the
    share to every station (stations in ``uplink_stations``: single_uplink whatever
    ``scenario`` says); ``double_downlink_pairs`` and ``swap_pairs`` add the two-station
    links (scenario double_downlink / swap: only the pairs).  A link runs in click mode when
    its id is in ``click_links`` or one of its stations is hardware-in-the-loop; swap links
    always run in count mode (the swap is a count-level model).
    """
    share = set(le_cfg["satellite_ids"]) if le_cfg["satellite_ids"] else None
    sats = [s for s in satellites if share is None or s in share]
    by_id = {st.id: st for st in stations}
    click = set(le_cfg["click_links"])
    out = []
    scen = le_cfg["scenario"]
    uplink = set(le_cfg.get("uplink_stations", ()))
    for sat in sats:
        for st in stations:
            if scen not in ("single_downlink", "single_uplink") and st.id not in uplink:
                continue
            lid = f"{sat}__{st.id}"
            hw = ("b",) if st.hardware_in_the_loop else ()
            mode = MODE_CLICK if (hw or lid in click) else MODE_COUNT
            out.append(LinkSpec(lid, "single_uplink" if st.id in uplink else scen, sat,
                                (st.id,), mode, hw))
        for group, key in (("double_downlink", "double_downlink_pairs"), ("swap", "swap_pairs")):
            for a, b in parse_pairs(le_cfg[key], f"link_emulator.{key}"):
                if a not in by_id or b not in by_id:
                    continue
                lid = f"{sat}__{a}__{b}"
                hw = tuple(e for e, s in (("a", a), ("b", b)) if by_id[s].hardware_in_the_loop)
                mode = MODE_CLICK if (group != "swap" and (hw or lid in click)) else MODE_COUNT
                out.append(LinkSpec(lid, group, sat, (a, b), mode, hw if group != "swap" else ()))
    return out


# ----------------------------------------------------------------------------- settings
def _index_of(angles, value):
    for i, a in enumerate(angles):
        d = (a - value) % 180.0
        if min(d, 180.0 - d) < 1e-9:
            return i
    return None


def link_settings(angles_a_deg, probs_a, angles_b_deg, probs_b, key_settings=True) -> Settings:
    """:class:`Settings` of a link from both parties' angle lists.

    CHSH pairs: A's {0, 45} deg and B's {-22.5, +22.5} deg where present (else each list's first
    two angles); key settings: {0, 45} deg at both ends where both have them and
    ``key_settings`` is set.
    """
    def chsh(angles, want):
        idx = [_index_of(angles, w) for w in want]
        if None in idx:
            if len(angles) < 2:
                raise ValueError(f"setting angles {tuple(angles)}: need at least 2 for CHSH")
            return (0, 1)
        return tuple(idx)
    key_a = key_b = ()
    if key_settings:
        ka = [_index_of(angles_a_deg, w) for w in KEY_DEG]
        kb = [_index_of(angles_b_deg, w) for w in KEY_DEG]
        if None not in ka and None not in kb:
            key_a, key_b = tuple(ka), tuple(kb)
    return Settings(angles_a_deg=tuple(angles_a_deg), angles_b_deg=tuple(angles_b_deg),
                    probs_a=tuple(probs_a) if probs_a else None,
                    probs_b=tuple(probs_b) if probs_b else None,
                    chsh_a=chsh(angles_a_deg, CHSH_A_DEG), chsh_b=chsh(angles_b_deg, CHSH_B_DEG),
                    key_a=key_a, key_b=key_b)


def settings_for(spec: LinkSpec, stations: dict, key_settings=True) -> Settings:
    """Settings of a link: single links satellite (A) vs station (B); else station vs station."""
    if len(spec.stations) == 1:
        st = stations[spec.stations[0]]
        return link_settings(SATELLITE_SETTING_ANGLES_DEG, None, st.setting_angles_deg,
                             st.setting_probabilities, key_settings)
    sa, sb = stations[spec.stations[0]], stations[spec.stations[1]]
    return link_settings(sa.setting_angles_deg, sa.setting_probabilities,
                         sb.setting_angles_deg, sb.setting_probabilities, key_settings)


# ----------------------------------------------------------------------------- geometry
class LinkSample(NamedTuple):
    """One ground link's geometry at ``stamp_ns`` (a LinkGeometry message's fields, SI)."""
    stamp_ns: int
    visible: bool
    range_m: float
    range_rate_mps: float
    elevation_rad: float
    light_time_s: float
    eta_total: float


def interpolate_sample(s0: LinkSample, s1: LinkSample, t_ns: int) -> LinkSample | None:
    """The link at ``t_ns`` in ``[s0.stamp_ns, s1.stamp_ns)``, linear in time; None if not
    visible at both samples."""
    if not (s0.visible and s1.visible):
        return None
    span = s1.stamp_ns - s0.stamp_ns
    f = 0.0 if span <= 0 else (t_ns - s0.stamp_ns) / span
    lerp = lambda a, b: a + (b - a) * f
    return LinkSample(int(t_ns), True, lerp(s0.range_m, s1.range_m),
                      lerp(s0.range_rate_mps, s1.range_rate_mps),
                      lerp(s0.elevation_rad, s1.elevation_rad),
                      lerp(s0.light_time_s, s1.light_time_s),
                      max(0.0, lerp(s0.eta_total, s1.eta_total)))


class WindowLink(NamedTuple):
    """Everything one window of one link needs: per-end eta, noise (Hz), light time."""
    budget: object                 # counts.LinkBudget or counts.SwapBudget
    light_time_a_s: float
    light_time_b_s: float
    light_time_rate_a: float
    light_time_rate_b: float


def _station_noise(st, receives=True):
    return float(noise.noise_rate_hz(st.background_rate_hz, st.dark_count_rate_hz, receives))


def window_budget(spec: LinkSpec, samples: dict, stations: dict, hw: channel.Hardware,
                  sat_background_hz: float = 0.0, swap_probability: float = 0.9):
    """:class:`WindowLink` of ``spec`` from its ground links' samples at the window start.

    ``samples`` maps each of ``spec.ground_links`` to a :class:`LinkSample` (or None: not
    visible, then the result is None).  ``hw`` gives the satellite's detector and dark counts.
    """
    ss = [samples.get(g) for g in spec.ground_links]
    if any(s is None for s in ss):
        return None
    c = channel.SPEED_OF_LIGHT_M_S
    sat_dark = float(noise.noise_rate_hz(0.0, hw.dark_count_hz, receives=False))
    if spec.scenario == "single_downlink":
        st, s = stations[spec.stations[0]], ss[0]
        budget = LinkBudget(hw.kappa_sat, s.eta_total, sat_dark, _station_noise(st))
        return WindowLink(budget, 0.0, s.light_time_s, 0.0, s.range_rate_mps / c)
    if spec.scenario == "single_uplink":
        st, s = stations[spec.stations[0]], ss[0]
        hw_st = replace(hw, r_gs_m=st.telescope_radius_m, kappa_gs=st.detector_efficiency)
        zenith = max(0.0, 0.5 * math.pi - s.elevation_rad)
        eta_up = float(channel.uplink_transmittance(s.range_m, zenith, hw_st))
        noise_sat = float(noise.noise_rate_hz(sat_background_hz, hw.dark_count_hz, True))
        budget = LinkBudget(eta_up, st.detector_efficiency, noise_sat,
                            _station_noise(st, receives=False))
        return WindowLink(budget, s.light_time_s, 0.0, s.range_rate_mps / c, 0.0)
    sta, stb = stations[spec.stations[0]], stations[spec.stations[1]]
    if spec.scenario == "double_downlink":
        budget = LinkBudget(ss[0].eta_total, ss[1].eta_total, _station_noise(sta),
                            _station_noise(stb))
        return WindowLink(budget, ss[0].light_time_s, ss[1].light_time_s,
                          ss[0].range_rate_mps / c, ss[1].range_rate_mps / c)
    if spec.scenario == "swap":
        a = LinkBudget(hw.kappa_sat, ss[0].eta_total, sat_dark, _station_noise(sta))
        b = LinkBudget(hw.kappa_sat, ss[1].eta_total, sat_dark, _station_noise(stb))
        return WindowLink(SwapBudget(a, b, swap_probability), ss[0].light_time_s,
                          ss[1].light_time_s, 0.0, 0.0)
    raise ValueError(f"unknown scenario {spec.scenario!r}")


# ----------------------------------------------------------------------------- one window
class CountWindow(NamedTuple):
    """Count-level result of one window."""
    table: np.ndarray           # int64 (nA, nB, 2, 2)
    singles_a: int
    singles_b: int
    accidentals_expected: float


@dataclass(frozen=True)
class PhysicsParams:
    """The ``bell`` / ``hardware`` numbers a window needs."""
    t_acq_s: float
    source_rate_hz: float
    tau_c_s: float
    model: str = "physical"

    @classmethod
    def from_config(cls, cfg: dict) -> "PhysicsParams":
        return cls(cfg["bell"]["t_acq_s"], cfg["hardware"]["source_rate_hz"],
                   cfg["bell"]["coincidence_window_s"], cfg["bell"]["accidental_model"])


def expected_accidentals(singles_a, singles_b, tau_c_s, t_acq_s) -> float:
    """Accidental coincidences expected from the singles of a window: ``S_A S_B tau_c / t_acq``."""
    if t_acq_s <= 0:
        return 0.0
    return float(singles_a) * float(singles_b) * tau_c_s / t_acq_s


def count_window(seed, link_id, k, wl: WindowLink, settings: Settings, p: PhysicsParams):
    """One window at count level; a :class:`CountWindow`.

    Single links: each cell ``Poisson(counts.cell_means)`` (the law of
    :func:`counts.sample_tables`); swap links: :func:`counts.sample_swap_tables`.

    Singles are drawn after the table, from the same window generator (Poisson of the rates).
    """
    rng = window_rng(seed, link_id, k, STREAM_EMIT)
    b = wl.budget
    if isinstance(b, SwapBudget):
        table = sample_swap_tables(rng, b, p.t_acq_s, 1, settings, p.source_rate_hz, p.tau_c_s,
                                   p.model)[0]
        rates_a = coincidence_rates(b.a.eta_a, b.a.eta_b, b.a.noise_a_hz, b.a.noise_b_hz,
                                    p.source_rate_hz, p.tau_c_s, p.model)
        rates_b = coincidence_rates(b.b.eta_a, b.b.eta_b, b.b.noise_a_hz, b.b.noise_b_hz,
                                    p.source_rate_hz, p.tau_c_s, p.model)
        sa, sb = float(rates_a.singles_b_hz), float(rates_b.singles_b_hz)
    else:
        # one window: every cell Poisson with its mean (counts.cell_means), drawn at once --
        # the law of counts.sample_tables, without its batching machinery
        r = coincidence_rates(b.eta_a, b.eta_b, b.noise_a_hz, b.noise_b_hz, p.source_rate_hz,
                              p.tau_c_s, p.model)
        means = cell_means(float(r.true_hz) * p.t_acq_s, float(r.accidental_hz) * p.t_acq_s,
                           settings, b.visibility)
        table = rng.poisson(means).astype(np.int64)
        sa, sb = float(r.singles_a_hz), float(r.singles_b_hz)
    n_a = int(rng.poisson(sa * p.t_acq_s))
    n_b = int(rng.poisson(sb * p.t_acq_s))
    return CountWindow(table, n_a, n_b, expected_accidentals(n_a, n_b, p.tau_c_s, p.t_acq_s))


def click_window(seed, link_id, k, wl: WindowLink, settings: Settings, p: PhysicsParams):
    """One window at click level (:func:`clicks.simulate_window`), time tags in ps since the
    window start; a :class:`clicks.Window`."""
    b = wl.budget
    if isinstance(b, SwapBudget):
        raise ValueError(f"{link_id}: swap links run at count level only")
    rng = window_rng(seed, link_id, k, STREAM_EMIT)
    return simulate_window(rng, b.eta_a, b.eta_b, p.t_acq_s, settings, p.source_rate_hz,
                           b.noise_a_hz, b.noise_b_hz, 0.0, wl.light_time_a_s, wl.light_time_b_s,
                           wl.light_time_rate_a, wl.light_time_rate_b, visibility=b.visibility)


def coincide_window(seed, link_id, k, end_a, end_b, settings: Settings, tau_c_s: float):
    """Coincidences of one window from both ends' clicks; a :class:`coincidence.Coincidences`.

    ``end_a`` / ``end_b``: ``(times_ps, setting, outcome, light_time_s, light_time_rate)`` with
    times in ps since the window start.  Multi-click outcomes come from the window's
    ``STREAM_COINCIDE`` generator.
    """
    ta, sa, oa, lta, lra = end_a
    tb, sb, ob, ltb, lrb = end_b
    off_a = light_time_offset_ps(ta, 0.0, lta, lra)
    off_b = light_time_offset_ps(tb, 0.0, ltb, lrb)
    rng = window_rng(seed, link_id, k, STREAM_COINCIDE)
    return find_coincidences(rng, ta, sa, oa, tb, sb, ob, tau_c_s, settings.n_a, settings.n_b,
                             off_a, off_b)


def ps_to_s(ps) -> float:
    return float(ps) / PS_PER_S


def epoch_ns_from_config(cfg: dict) -> int:
    """The schedule's epoch: ``time.start_utc`` as integer ns (as the ephemeris model does)."""
    from .orbits import parse_utc
    return int(round(parse_utc(cfg["time"]["start_utc"], "time.start_utc").timestamp())) * NS_PER_S


def schedule_from_config(cfg: dict) -> WindowSchedule:
    """:class:`WindowSchedule` of a loaded config (ValueError naming the key if inconsistent)."""
    return WindowSchedule.from_config(cfg, epoch_ns_from_config(cfg))


class GeometryHistory:
    """The last ``size`` geometry samples (stamp ns -> {ground link id: LinkSample}), in order.

    :meth:`link_samples` gives a link's samples at a window start from the two samples around
    it, exactly as the emulator does (so a station client can do the same).  With
    ``max_span_ns`` (the ephemeris' publication step), two samples further apart -- a lost or
    skipped publication -- bracket nothing: such windows are not emulated (and are counted by
    the caller), so every emulated window is reproducible from the regular sample grid.
    """

    def __init__(self, size: int = 32, max_span_ns: int | None = None):
        self.size = size
        self.max_span_ns = max_span_ns
        self.samples = []

    def add(self, stamp_ns: int, samples: dict) -> bool:
        """Append a sample; False (and nothing stored) unless it is newer than the last one."""
        if self.samples and stamp_ns <= self.samples[-1][0]:
            return False
        self.samples.append((int(stamp_ns), samples))
        del self.samples[:-self.size]
        return True

    @property
    def latest_ns(self):
        return self.samples[-1][0] if self.samples else None

    def _stamps(self, t_ns: int):
        """Indices of consecutive samples with ``t0 <= t_ns < t1`` (strict on the right, so the
        bracket of an instant never depends on whether a later sample has arrived), or None."""
        h = self.samples
        for i in range(len(h) - 1, 0, -1):
            if h[i - 1][0] <= t_ns < h[i][0]:
                if self.max_span_ns is not None and h[i][0] - h[i - 1][0] > self.max_span_ns:
                    return None
                return i - 1, i
            if h[i][0] < t_ns:
                break
        return None

    def bracket(self, t_ns: int):
        """``(s0, s1)`` with ``s0.stamp <= t_ns < s1.stamp`` (consecutive samples), or None."""
        ij = self._stamps(t_ns)
        return None if ij is None else (self.samples[ij[0]][1], self.samples[ij[1]][1])

    def visible_links(self, t_ns: int, plan: dict, plan_version: int = 0):
        """``(bracket, [link ids of plan visible at both samples])`` for a window at ``t_ns``.

        ``plan`` maps link id -> (LinkSpec, ...); cached per bracket and ``plan_version`` (bump
        it when the plan changes), so a window costs only its visible links."""
        ij = self._stamps(t_ns)
        if ij is None:
            return None, []
        s0, s1 = self.samples[ij[0]][1], self.samples[ij[1]][1]
        key = (self.samples[ij[0]][0], self.samples[ij[1]][0], plan_version)
        if getattr(self, "_vis_key", None) != key:
            ok = lambda g: g in s0 and g in s1 and s0[g].visible and s1[g].visible
            self._vis = [lid for lid, v in plan.items() if all(ok(g) for g in v[0].ground_links)]
            self._vis_key = key
        return (s0, s1), self._vis

    def link_samples(self, spec: LinkSpec, t_ns: int):
        """``{ground link: LinkSample or None}`` of ``spec`` at ``t_ns``; None without a bracket."""
        br = self.bracket(t_ns)
        if br is None:
            return None
        s0, s1 = br
        out = {}
        for g in spec.ground_links:
            a, b = s0.get(g), s1.get(g)
            out[g] = interpolate_sample(a, b, t_ns) if a and b else None
        return out
