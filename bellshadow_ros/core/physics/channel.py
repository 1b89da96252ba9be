"""Channel transmittance of free-space optical links (docs/physics.md §2).

Every function takes numpy arrays and broadcasts; SI units throughout
(metres, radians).  The model is the paper's (Table I and its eq. for
``eta_down`` / ``eta_up``):

* Rayleigh range ``zR = pi w0**2 / lambda``;
  beam radius ``w(L) = w0 sqrt(1 + (L/zR)**2)``;
* diffraction ``eta_fs = 1 - exp(-2 r**2 / w(L)**2)`` for a receiver of
  aperture radius ``r``;
* atmosphere ``eta_atm = eta_zenith ** X(z)`` with air mass ``X``: ``"secz"``
  (``X = sec z``, the paper's choice) or ``"kasten_young"`` (bounded,
  ``X(90 deg) ~ 38``);
* detectors ``sat_detector_efficiency``, ``detector_efficiency``.

Each end of a pair has its own transmittance: an end that receives over a
link gets ``eta_fs * eta_atm * kappa_rx``; an end measuring its photon
locally at the source gets ``kappa_local``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..earth.stations import Station
from ..fields import Choice, Key, Number, Section, check_field
from ..units import SPEED_OF_LIGHT_M_S
from .checks import check_nonneg, check_probability

AIR_MASS_MODELS = ("secz", "kasten_young")



class HardwareKeys(Section):
    """Satellite and source hardware, and the atmosphere (paper Table I): the fields of the
    config's ``hardware`` section (:class:`..config.schema.Hardware`), declared here so that
    :class:`Hardware` takes its defaults from them."""

    wavelength_m: Number(1e-7, 1e-5) = Key(810e-9, "photon wavelength [m]")
    sat_telescope_radius_m: Number(1e-3, 10.0) = Key(0.10, "satellite telescope aperture "
                                                           "radius [m]")
    sat_detector_efficiency: Number(0.0, 1.0) = Key(0.5, "satellite detector efficiency")
    sat_dark_count_rate_hz: Number(0.0, 1e9) = Key(1e2, "dark-count rate of the satellite "
                                                        "detectors [Hz]")
    sat_background_rate_hz: Number(0.0, 1e9) = Key(0.0, "background click rate at a receiving "
                                                        "satellite telescope [Hz]")
    source_rate_hz: Number(0.0, 1e12) = Key(1e7, "entangled-pair rate of the source [Hz]")
    eta_zenith: Number(0.0, 1.0) = Key(0.5, "atmospheric transmittance at zenith")
    air_mass: Choice(AIR_MASS_MODELS) = Key("secz", "air-mass model of the atmosphere")


#: The fields of :class:`Hardware` that are a station's (their defaults and ranges too).
_STATION_FIELDS = ("telescope_radius_m", "detector_efficiency")


def _key(name: str):
    return HardwareKeys.model_fields[name].default


def _station(name: str):
    return Station.model_fields[name].default


@dataclass(frozen=True)
class Hardware:
    """Link hardware; every default and range is the schema's (paper Table I; a value outside
    its range: ValueError naming it): the ``hardware`` section
    (:class:`HardwareKeys`) and, for the ground end's ``telescope_radius_m`` and
    ``detector_efficiency``, a station's (:class:`..earth.stations.Station`).

    ``wavelength_m``; telescope radii ``sat_telescope_radius_m`` and ``telescope_radius_m`` (the
    transmitter radius is the beam waist w0); detector efficiencies ``sat_detector_efficiency``,
    ``detector_efficiency``; zenith atmospheric transmittance ``eta_zenith``; pair rate
    ``source_rate_hz``; ``sat_dark_count_rate_hz`` of the satellite's detectors. A ground end's
    noise is the ground end's own (a station's or :class:`..shadow.params.GroundEnd`'s).
    """

    wavelength_m: float = _key("wavelength_m")
    sat_telescope_radius_m: float = _key("sat_telescope_radius_m")
    telescope_radius_m: float = _station("telescope_radius_m")
    sat_detector_efficiency: float = _key("sat_detector_efficiency")
    detector_efficiency: float = _station("detector_efficiency")
    eta_zenith: float = _key("eta_zenith")
    source_rate_hz: float = _key("source_rate_hz")
    sat_dark_count_rate_hz: float = _key("sat_dark_count_rate_hz")
    air_mass: str = _key("air_mass")

    def __post_init__(self):
        # every value as the schema takes it: its ranges and choices are the only ones
        for name in self.__dataclass_fields__:
            check_field(Station if name in _STATION_FIELDS else HardwareKeys, name,
                        getattr(self, name))


def hardware_from_config(cfg: dict) -> Hardware:
    """The :class:`Hardware` of a loaded config: its ``hardware`` section (same key names) and
    the ``station_defaults`` telescope and detector efficiency (where ``cfg`` has them)."""
    hw = cfg["hardware"]
    sd = cfg.get("station_defaults", {})
    return Hardware(**{k: hw[k] for k in Hardware.__dataclass_fields__ if k in hw},
                    **{k: sd[k] for k in ("telescope_radius_m", "detector_efficiency") if k in sd})


def rayleigh_range_m(w0_m, wavelength_m=Hardware.wavelength_m):
    """Rayleigh range ``pi w0**2 / lambda`` of a Gaussian beam of waist ``w0_m``."""
    w0 = check_nonneg("w0_m", w0_m)
    lam = check_nonneg("wavelength_m", wavelength_m)
    return np.pi * w0 ** 2 / lam


def beam_radius_m(range_m, w0_m, wavelength_m=Hardware.wavelength_m):
    """Beam radius ``w(L) = w0 sqrt(1 + (L/zR)**2)`` at distance ``range_m``."""
    L = check_nonneg("range_m", range_m)
    zr = rayleigh_range_m(w0_m, wavelength_m)
    return np.asarray(w0_m, dtype=float) * np.sqrt(1.0 + (L / zr) ** 2)


def eta_fs(range_m, w0_m, r_rx_m, wavelength_m=Hardware.wavelength_m):
    """Diffraction transmittance ``1 - exp(-2 r**2 / w(L)**2)``.

    ``w0_m`` is the transmitter aperture radius (beam waist), ``r_rx_m``
    the receiver aperture radius, ``range_m`` the link length.
    """
    r = check_nonneg("r_rx_m", r_rx_m)
    w = beam_radius_m(range_m, w0_m, wavelength_m)
    return -np.expm1(-2.0 * r ** 2 / w ** 2)


def air_mass(zenith_rad, model=Hardware.air_mass):
    """Relative air mass X at zenith angle ``zenith_rad``.

    ``model="secz"``: ``X = 1 / cos z`` (the paper; diverges at the horizon).
    ``model="kasten_young"``: Kasten & Young (1989),
    ``X = 1 / (cos z + 0.50572 (96.07995 - z_deg) ** -1.6364)``, bounded
    (about 38 at the horizon).  Both return ``inf`` for ``z >= 90 deg``
    (below the horizon: no link, ``eta_atm = 0``).
    """
    z = np.asarray(zenith_rad, dtype=float)
    if np.isnan(z).any():
        raise ValueError("zenith_rad contains NaN")
    if (z < 0).any():
        raise ValueError("zenith_rad must be >= 0")
    below = z >= np.pi / 2
    zc = np.where(below, 0.0, z)
    if model == "secz":
        x = 1.0 / np.cos(zc)
    elif model == "kasten_young":
        z_deg = np.degrees(zc)
        x = 1.0 / (np.cos(zc) + 0.50572 * (96.07995 - z_deg) ** -1.6364)
    else:
        raise ValueError(f"model must be one of {AIR_MASS_MODELS}, got {model!r}")
    return np.where(below, np.inf, x)


def eta_atm(zenith_rad, eta_zenith=Hardware.eta_zenith, model=Hardware.air_mass):
    """Atmospheric transmittance ``eta_zenith ** X(z)``; 0 below the horizon."""
    ez = check_probability("eta_zenith", eta_zenith)
    x = air_mass(zenith_rad, model)
    with np.errstate(divide="ignore", over="ignore", under="ignore"):
        out = np.where(np.isinf(x), 0.0, ez ** np.where(np.isinf(x), 1.0, x))
    return out


def downlink_transmittance(range_m, zenith_rad, hw=Hardware()):  # noqa: B008
    """Ground (receiving) end of a downlink: ``eta_fs * eta_atm * detector_efficiency``.

    Transmitter w0 = ``hw.sat_telescope_radius_m``, receiver r = ``hw.telescope_radius_m``.  The
    paper's ``eta_down`` is this times ``hw.sat_detector_efficiency``.
    """
    return (eta_fs(range_m, hw.sat_telescope_radius_m, hw.telescope_radius_m, hw.wavelength_m)
            * eta_atm(zenith_rad, hw.eta_zenith, hw.air_mass) * hw.detector_efficiency)


def uplink_transmittance(range_m, zenith_rad, hw=Hardware()):  # noqa: B008
    """Satellite (receiving) end of an uplink: ``eta_fs * eta_atm * sat_detector_efficiency``.

    Transmitter w0 = ``hw.telescope_radius_m``, receiver r = ``hw.sat_telescope_radius_m``.  The
    paper's ``eta_up`` is this times ``hw.detector_efficiency``.
    """
    return (eta_fs(range_m, hw.telescope_radius_m, hw.sat_telescope_radius_m, hw.wavelength_m)
            * eta_atm(zenith_rad, hw.eta_zenith, hw.air_mass) * hw.sat_detector_efficiency)


def light_time_s(range_m):
    """One-way light time ``L / c`` in seconds."""
    return check_nonneg("range_m", range_m) / SPEED_OF_LIGHT_M_S
