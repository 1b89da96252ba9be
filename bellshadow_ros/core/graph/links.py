"""Every link of a constellation at one instant: geometry, visibility and transmittance.

:func:`compute_links` takes the satellites' states and the station registry and returns
:class:`LinkSet`, flat arrays with one entry per link: first every satellite-station pair
(satellite-major order), then, when enabled, every unordered satellite-satellite pair.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..earth.geometry import ground_links, line_of_sight_clear, space_links
from ..earth.orbits import ConstellationState
from ..earth.stations import StationRegistry
from ..physics import channel

KIND_SPACE_GROUND = 0
KIND_SPACE_SPACE = 1


def link_id(end_a: str, end_b: str) -> str:
    """The id of the link from ``end_a`` to ``end_b``: ``"<end_a>__<end_b>"``."""
    return f"{end_a}__{end_b}"


@dataclass
class LinkSet:
    """Flat per-link arrays (length n_links); angles in radians, SI units throughout."""

    link_ids: list
    end_a: list
    end_b: list
    kind: np.ndarray
    range_m: np.ndarray
    range_rate_mps: np.ndarray
    elevation_rad: np.ndarray
    azimuth_rad: np.ndarray
    visible: np.ndarray
    light_time_s: np.ndarray
    eta_diffraction: np.ndarray
    eta_atmosphere: np.ndarray
    eta_detector: np.ndarray

    @property
    def eta_total(self) -> np.ndarray:
        return self.eta_diffraction * self.eta_atmosphere * self.eta_detector

    def __len__(self):
        return len(self.link_ids)

    def subset(self, keep: np.ndarray) -> "LinkSet":
        """The links where the boolean array ``keep`` (length n_links) is True, in order."""
        idx = np.flatnonzero(keep)
        pick = [self.link_ids, self.end_a, self.end_b]
        lists = [[x[i] for i in idx] for x in pick]
        arrays = {f.name: getattr(self, f.name)[idx] for f in fields(self)
                  if f.name not in ("link_ids", "end_a", "end_b")}
        return LinkSet(*lists, **arrays)


class LinkModel:
    """Computes a :class:`LinkSet` from states and stations, with the configured hardware.

    Ground links are downlinks (the satellite transmits with its telescope as beam waist, the
    station's telescope receives); the air mass model is ``hardware.air_mass``.

    ``space_links`` adds satellite-satellite links, visible when the line of sight clears the
    Earth plus ``atmosphere_margin_m``.
    """

    def __init__(self, hardware: channel.Hardware, space_links: bool = False,
                 atmosphere_margin_m: float = 100e3):
        self.hardware = hardware
        self.space_links = space_links
        self.atmosphere_margin_m = atmosphere_margin_m
        self._ids_key, self._ids_memo = None, None    # the link ids of the last ends (_ids)

    def compute(self, state: ConstellationState, registry: StationRegistry) -> LinkSet:
        n_sat, n_gs = len(state.ids), len(registry)
        gs = registry.arrays()
        g = ground_links(state.position_ecef_m[:, None, :], state.velocity_ecef_mps[:, None, :],
                         gs["position_m"][None, :, :], gs["enu"][None, :, :, :])
        visible = (g.elevation_rad >= gs["elevation_mask_rad"][None, :]) & state.ok[:, None]
        zenith = np.clip(g.zenith_rad, 0.0, 0.5 * np.pi)
        eta_fs = channel.eta_fs(g.range_m, self.hardware.sat_telescope_radius_m,
                                gs["telescope_radius_m"][None, :], self.hardware.wavelength_m)
        eta_atm = np.where(visible, channel.eta_atm(zenith, self.hardware.eta_zenith,
                                                    self.hardware.air_mass), 0.0)
        eta_det = np.broadcast_to(gs["detector_efficiency"][None, :], (n_sat, n_gs))
        parts = {
            "kind": np.full(n_sat * n_gs, KIND_SPACE_GROUND, np.uint8),
            "range_m": g.range_m.ravel(), "range_rate_mps": g.range_rate_mps.ravel(),
            "elevation_rad": g.elevation_rad.ravel(), "azimuth_rad": g.azimuth_rad.ravel(),
            "visible": visible.ravel(), "light_time_s": g.light_time_s.ravel(),
            "eta_diffraction": eta_fs.ravel(), "eta_atmosphere": eta_atm.ravel(),
            "eta_detector": eta_det.ravel(),
        }
        if self.space_links and n_sat > 1:
            i, j = np.triu_indices(n_sat, k=1)
            p, v = state.position_ecef_m, state.velocity_ecef_mps
            rng_m, rate, lt = space_links(p[i], v[i], p[j], v[j])
            vis = (line_of_sight_clear(p[i], p[j], self.atmosphere_margin_m)
                   & state.ok[i] & state.ok[j])
            r_sat = self.hardware.sat_telescope_radius_m
            extra = {
                "kind": np.full(len(i), KIND_SPACE_SPACE, np.uint8),
                "range_m": rng_m, "range_rate_mps": rate,
                "elevation_rad": np.zeros(len(i)), "azimuth_rad": np.zeros(len(i)),
                "visible": vis, "light_time_s": lt,
                "eta_diffraction": channel.eta_fs(rng_m, r_sat, r_sat, self.hardware.wavelength_m),
                "eta_atmosphere": np.ones(len(i)),
                "eta_detector": np.full(len(i), self.hardware.sat_detector_efficiency),
            }
            parts = {k: np.concatenate([parts[k], extra[k]]) for k in parts}
        return LinkSet(*self._ids(list(state.ids), list(registry.ids)), **parts)

    def _ids(self, sat_ids: list, station_ids: list) -> tuple:
        """``(link ids, ends a, ends b)`` in :meth:`compute`'s order, made once for a set of
        satellites and stations (100 000 links: 60 ms a sample) and shared by the LinkSets
        of every sample after (read them, do not change them)."""
        key = (sat_ids, station_ids, self.space_links)
        if self._ids_key != key:
            ends_a = [s for s in sat_ids for _ in station_ids]
            ends_b = [s for _ in sat_ids for s in station_ids]
            if self.space_links and len(sat_ids) > 1:
                i, j = np.triu_indices(len(sat_ids), k=1)
                ends_a += [sat_ids[k] for k in i]
                ends_b += [sat_ids[k] for k in j]
            self._ids_key = key
            self._ids_memo = ([link_id(a, b) for a, b in zip(ends_a, ends_b)], ends_a, ends_b)
        return self._ids_memo
