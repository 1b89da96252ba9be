"""The state of a link in a window: geometry samples, interpolation, per-end budget.

:func:`interpolate_sample` / :func:`window_budget`: the link state of a window from the two
geometry samples around its start (linear in time), turned into per-end transmittances and
noise with :mod:`..physics.channel` and :mod:`..physics.noise`; :class:`GeometryHistory`
keeps the samples a node has received.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Mapping
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from ..earth.geometry import up_vector
from ..physics import channel, noise
from ..physics.rates import LinkBudget, SwapBudget
from ..physics.scenarios import DOUBLE_DOWNLINK, SINGLE_DOWNLINK, SINGLE_UPLINK, SWAP
from ..units import SPEED_OF_LIGHT_M_S
from .plan import LinkSpec


# ----------------------------------------------------------------------------- geometry
class LinkSample(NamedTuple):
    """One ground link's geometry at ``stamp_ns`` (a row of a LinkGeometryArray's columns, SI)."""
    stamp_ns: int
    visible: bool
    range_m: float
    range_rate_mps: float
    elevation_rad: float
    light_time_s: float
    eta_total: float


class SampleColumns(Mapping):
    """``{ground link id: LinkSample}`` of one geometry sample kept as its columns, so that a
    sample of thousands of links costs a few array copies, not a LinkSample each: one is made
    only when read. ``index``: link id -> row; ``visible``: bool per row; ``values``: float64
    rows of range_m, range_rate_mps, elevation_rad, light_time_s, eta_total; ``satellite_ids``:
    the satellites the links name, sorted. Setting a link replaces its sample."""

    __slots__ = ("stamp_ns", "index", "_visible", "_values", "satellite_ids", "_set")

    def __init__(self, stamp_ns: int, index: dict, visible, values, satellite_ids: list):
        self.stamp_ns, self.index = int(stamp_ns), index
        self._visible, self._values = visible, values
        self.satellite_ids = satellite_ids
        self._set = {}

    def __getitem__(self, g: str) -> LinkSample:
        s = self._set.get(g)
        if s is not None:
            return s
        i = self.index[g]
        return LinkSample(self.stamp_ns, bool(self._visible[i]), *self._values[i].tolist())

    def __setitem__(self, g: str, sample: LinkSample) -> None:
        if g not in self.index:
            raise KeyError(g)
        self._set[g] = sample

    def __contains__(self, g) -> bool:
        return g in self.index

    def __iter__(self):
        return iter(self.index)

    def __len__(self) -> int:
        return len(self.index)

    def is_visible(self, g: str) -> bool:
        """``self[g].visible`` without making the sample."""
        s = self._set.get(g)
        return bool(s.visible) if s is not None else bool(self._visible[self.index[g]])


def _visible(samples, g: str) -> bool:
    return samples.is_visible(g) if isinstance(samples, SampleColumns) else samples[g].visible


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


class SunBackgrounds:
    """Each station's background (Hz) under the Sun (config ``background.model: sun``): its
    ``background_rate_hz`` at night, ``day_rate_hz`` by day
    (:func:`..physics.noise.sun_background_hz`), evaluated once per whole sim second of
    ``step_s`` (the Sun moves 0.004 deg a second), so every window of that second, in any
    process, gets the same rate."""

    def __init__(self, day_rate_hz: float, step_s: float = 1.0):
        self.day_rate_hz = float(day_rate_hz)
        self.step_ns = int(round(step_s * 1e9))
        self._key, self._sun, self._rates = None, None, {}

    def at(self, t_ns: int, stations: dict) -> dict:
        """``{station id: background Hz}`` of ``stations`` (id -> GroundStation) at ``t_ns``."""
        key = int(t_ns) // self.step_ns
        if key != self._key:
            self._key, self._rates = key, {}
            self._sun = noise.sun_direction_ecef(key * self.step_ns)
        for sid, st in stations.items():
            if sid not in self._rates:
                up = np.asarray(up_vector(math.radians(st.latitude_deg),
                                          math.radians(st.longitude_deg)), float)
                self._rates[sid] = float(noise.sun_background_hz(
                    up, self._sun, st.background_rate_hz, self.day_rate_hz))
        return self._rates


@functools.lru_cache(maxsize=65536)
def noise_hz(background_rate_hz: float, dark_count_rate_hz: float, receives: bool) -> float:
    """:func:`..physics.noise.noise_rate_hz` of scalars, Hz: a window of thousands of links
    asks for the same few stations' rates."""
    return float(noise.noise_rate_hz(background_rate_hz, dark_count_rate_hz, receives))


def station_noise_hz(st, receives=True, backgrounds=None) -> float:
    """A station's noise rate, Hz: its background (or ``backgrounds[st.id]``) and dark counts."""
    bg = st.background_rate_hz if backgrounds is None else backgrounds[st.id]
    return noise_hz(float(bg), float(st.dark_count_rate_hz), bool(receives))


def window_budget(spec: LinkSpec, samples: dict, stations: dict, hw: channel.Hardware,
                  sat_background_rate_hz: float = 0.0, swap_probability: float = 0.9,
                  backgrounds: dict | None = None):
    """:class:`WindowLink` of ``spec`` from its ground links' samples at the window start.

    ``samples`` maps each of ``spec.ground_links`` to a :class:`LinkSample` (or None: not
    visible, then the result is None).  ``hw`` gives the satellite's detector and dark counts.
    ``backgrounds``: each station's background (Hz) in place of its own
    (:class:`SunBackgrounds`).
    """
    ss = [samples.get(g) for g in spec.ground_links]
    if any(s is None for s in ss):
        return None
    bgs = backgrounds
    c = SPEED_OF_LIGHT_M_S
    sat_dark = noise_hz(0.0, float(hw.sat_dark_count_rate_hz), False)
    if spec.scenario == SINGLE_DOWNLINK:
        st, s = stations[spec.stations[0]], ss[0]
        budget = LinkBudget(hw.sat_detector_efficiency, s.eta_total, sat_dark,
                            station_noise_hz(st, True, bgs))
        return WindowLink(budget, 0.0, s.light_time_s, 0.0, s.range_rate_mps / c)
    if spec.scenario == SINGLE_UPLINK:
        st, s = stations[spec.stations[0]], ss[0]
        hw_st = replace(hw, telescope_radius_m=st.telescope_radius_m,
                        detector_efficiency=st.detector_efficiency)
        zenith = max(0.0, 0.5 * math.pi - s.elevation_rad)
        eta_up = float(channel.uplink_transmittance(s.range_m, zenith, hw_st))
        noise_sat = noise_hz(float(sat_background_rate_hz), float(hw.sat_dark_count_rate_hz),
                              True)
        budget = LinkBudget(eta_up, st.detector_efficiency, noise_sat,
                            station_noise_hz(st, False, bgs))
        return WindowLink(budget, s.light_time_s, 0.0, s.range_rate_mps / c, 0.0)
    sta, stb = stations[spec.stations[0]], stations[spec.stations[1]]
    if spec.scenario == DOUBLE_DOWNLINK:
        budget = LinkBudget(ss[0].eta_total, ss[1].eta_total, station_noise_hz(sta, True, bgs),
                            station_noise_hz(stb, True, bgs))
        return WindowLink(budget, ss[0].light_time_s, ss[1].light_time_s,
                          ss[0].range_rate_mps / c, ss[1].range_rate_mps / c)
    if spec.scenario == SWAP:
        eff = hw.sat_detector_efficiency
        a = LinkBudget(eff, ss[0].eta_total, sat_dark, station_noise_hz(sta, True, bgs))
        b = LinkBudget(eff, ss[1].eta_total, sat_dark, station_noise_hz(stb, True, bgs))
        return WindowLink(SwapBudget(a, b, swap_probability), ss[0].light_time_s,
                          ss[1].light_time_s, 0.0, 0.0)
    raise ValueError(f"unknown scenario {spec.scenario!r}")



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
        self._stamp_list = []        # the samples' stamps, for bisection
        self.visible_key = None      # (stamps of the bracket, plan version) of visible_links

    def add(self, stamp_ns: int, samples: dict) -> bool:
        """Append a sample; False (and nothing stored) unless it is newer than the last one."""
        if self.samples and stamp_ns <= self.samples[-1][0]:
            return False
        self.samples.append((int(stamp_ns), samples))
        self._stamp_list.append(int(stamp_ns))
        del self.samples[:-self.size]
        del self._stamp_list[:-self.size]
        return True

    @property
    def latest_ns(self):
        return self.samples[-1][0] if self.samples else None

    def _stamps(self, t_ns: int):
        """Indices of consecutive samples with ``t0 <= t_ns < t1`` (strict on the right, so the
        bracket of an instant never depends on whether a later sample has arrived), or None."""
        stamps = self._stamp_list
        i = bisect.bisect_right(stamps, t_ns)          # stamps[i - 1] <= t_ns < stamps[i]
        if i == 0 or i == len(stamps):
            return None
        if self.max_span_ns is not None and stamps[i] - stamps[i - 1] > self.max_span_ns:
            return None
        return i - 1, i

    def bracket(self, t_ns: int):
        """``(s0, s1)`` with ``s0.stamp <= t_ns < s1.stamp`` (consecutive samples), or None."""
        ij = self._stamps(t_ns)
        return None if ij is None else (self.samples[ij[0]][1], self.samples[ij[1]][1])

    def visible_links(self, t_ns: int, plan: dict, plan_version: int = 0):
        """``(bracket, [link ids of plan visible at both samples])`` for a window at ``t_ns``.

        ``plan`` maps link id -> (LinkSpec, ...); cached per bracket and ``plan_version`` (bump
        it when the plan changes; :attr:`visible_key` names the one cached), so a window
        costs only its visible links."""
        ij = self._stamps(t_ns)
        if ij is None:
            return None, []
        s0, s1 = self.samples[ij[0]][1], self.samples[ij[1]][1]
        key = (self.samples[ij[0]][0], self.samples[ij[1]][0], plan_version)
        if self.visible_key != key:
            ok = lambda g: g in s0 and g in s1 and _visible(s0, g) and _visible(s1, g)
            self._vis = [lid for lid, v in plan.items() if all(ok(g) for g in v[0].ground_links)]
            self.visible_key = key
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

