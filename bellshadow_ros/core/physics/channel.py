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

from ..units import SPEED_OF_LIGHT_M_S
from .checks import check_nonneg, check_probability

AIR_MASS_MODELS = ("secz", "kasten_young")


@dataclass(frozen=True)
class Hardware:
    """Link hardware, defaults from the paper's Table I.

    ``wavelength_m`` 810 nm; telescope radii ``sat_telescope_radius_m`` = 10 cm and
    ``telescope_radius_m`` = 60 cm (the transmitter radius is the beam waist w0);
    detector efficiencies ``sat_detector_efficiency``, ``detector_efficiency`` = 0.5; zenith
    atmospheric transmittance ``eta_zenith`` = 0.5; pair rate
    ``source_rate_hz`` = 1e7; ``sat_dark_count_rate_hz`` of the satellite's detectors;
    a ground end's defaults ``background_rate_hz`` (per receiving telescope, paper range
    1-100 kHz) and ``dark_count_rate_hz`` (per detector, paper range 0.1-10 kHz) where a
    scenario is given none; coincidence window ``coincidence_window_s`` = 1 ns; satellite altitude
    ``altitude_m`` (informational: geometry comes from elsewhere).
    """

    wavelength_m: float = 810e-9
    sat_telescope_radius_m: float = 0.10
    telescope_radius_m: float = 0.60
    sat_detector_efficiency: float = 0.5
    detector_efficiency: float = 0.5
    eta_zenith: float = 0.5
    source_rate_hz: float = 1e7
    background_rate_hz: float = 1e3
    dark_count_rate_hz: float = 100.0
    sat_dark_count_rate_hz: float = 100.0
    coincidence_window_s: float = 1e-9
    altitude_m: float = 500e3
    air_mass: str = "secz"

    def __post_init__(self):
        for name in ("wavelength_m", "sat_telescope_radius_m", "telescope_radius_m",
                     "source_rate_hz", "coincidence_window_s"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("sat_detector_efficiency", "detector_efficiency", "eta_zenith"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
        for name in ("background_rate_hz", "dark_count_rate_hz", "sat_dark_count_rate_hz",
                     "altitude_m"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.air_mass not in AIR_MASS_MODELS:
            raise ValueError(
                f"air_mass must be one of {AIR_MASS_MODELS}, got {self.air_mass!r}")


def hardware_from_config(cfg: dict) -> Hardware:
    """The :class:`Hardware` of a loaded config's ``hardware`` section (same key names)."""
    hw = cfg["hardware"]
    return Hardware(
        wavelength_m=hw["wavelength_m"],
        sat_telescope_radius_m=hw["sat_telescope_radius_m"],
        sat_detector_efficiency=hw["sat_detector_efficiency"],
        eta_zenith=hw["eta_zenith"],
        source_rate_hz=hw["source_rate_hz"],
        sat_dark_count_rate_hz=hw["sat_dark_count_rate_hz"],
        air_mass=hw["air_mass"],
    )


def rayleigh_range_m(w0_m, wavelength_m=810e-9):
    """Rayleigh range ``pi w0**2 / lambda`` of a Gaussian beam of waist ``w0_m``."""
    w0 = check_nonneg("w0_m", w0_m)
    lam = check_nonneg("wavelength_m", wavelength_m)
    return np.pi * w0 ** 2 / lam


def beam_radius_m(range_m, w0_m, wavelength_m=810e-9):
    """Beam radius ``w(L) = w0 sqrt(1 + (L/zR)**2)`` at distance ``range_m``."""
    L = check_nonneg("range_m", range_m)
    zr = rayleigh_range_m(w0_m, wavelength_m)
    return np.asarray(w0_m, dtype=float) * np.sqrt(1.0 + (L / zr) ** 2)


def eta_fs(range_m, w0_m, r_rx_m, wavelength_m=810e-9):
    """Diffraction transmittance ``1 - exp(-2 r**2 / w(L)**2)``.

    ``w0_m`` is the transmitter aperture radius (beam waist), ``r_rx_m``
    the receiver aperture radius, ``range_m`` the link length.
    """
    r = check_nonneg("r_rx_m", r_rx_m)
    w = beam_radius_m(range_m, w0_m, wavelength_m)
    return -np.expm1(-2.0 * r ** 2 / w ** 2)


def air_mass(zenith_rad, model="secz"):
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


def eta_atm(zenith_rad, eta_zenith=0.5, model="secz"):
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
