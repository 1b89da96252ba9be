"""Ground stations and the live station registry.

A :class:`GroundStation` is the GroundStation message as a frozen dataclass, with units in
every name. :func:`station_from_dict` is the one place a station is checked, whether it comes
from a config file or from a runtime registration: a bad value raises :class:`StationError`
naming the field. Its ranges are those of the configuration schema's station model
(:class:`..config.schema.Station`, which also holds the defaults of a config file's stations).
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np

from ..fields import NODE_NAME_PATTERN, Flag, Key, NodeName, Number, Section, Text, field_range
from .geometry import enu_basis, geodetic_to_ecef

#: Default analyser angles of a ground station: the CHSH party B set, degrees.
DEFAULT_SETTING_ANGLES_DEG = (-22.5, 22.5)

#: The keys a ground station must give itself (``station_defaults`` cannot fill them).
STATION_REQUIRED = ("id", "latitude_deg", "longitude_deg")
#: A station id (it becomes part of topic names); ``station_from_dict`` enforces it.
STATION_ID_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,62}$"


class Station(Section):
    """One optical ground station: the GroundStation message, field for field."""

    id: Text = Key(..., "unique id, letters, digits and _ (starts with a letter, at most 63 "
                        "characters: it becomes part of topic names)", examples=["nyc"],
                   json_schema_extra={"pattern": STATION_ID_PATTERN})
    latitude_deg: Number(-90.0, 90.0) = Key(..., "WGS84 geodetic latitude, north [deg]",
                                            examples=[40.7128])
    longitude_deg: Number(-180.0, 180.0) = Key(..., "WGS84 longitude, east [deg]",
                                               examples=[-74.006])
    height_m: Number(-500.0, 10000.0) = Key(0.0, "height above the WGS84 ellipsoid [m]")
    telescope_radius_m: Number(1e-3, 10.0) = Key(0.60, "telescope aperture radius (paper: "
                                                       "0.60) [m]")
    detector_efficiency: Number(0.0, 1.0) = Key(0.5, "detector efficiency (paper kappa_gs: 0.5)")
    background_rate_hz: Number(0.0, 1e9) = Key(1e3, "background click rate at the telescope "
                                                    "(paper: 1e3..1e5) [Hz]")
    dark_count_rate_hz: Number(0.0, 1e9) = Key(1e2, "dark-count rate of the detectors (paper: "
                                                    "1e2..1e4) [Hz]")
    elevation_mask_deg: Number(-5.0, 90.0) = Key(0.0, "links below this elevation are not "
                                                      "visible [deg]")
    setting_angles_deg: Optional[list[Number()]] = Key(
        None, "analyser angles; default: the Bell party B set [deg]")
    setting_probabilities: Optional[list[Number(0.0, 1.0)]] = Key(
        None, "probability of each setting angle, summing to 1; default: uniform")
    hardware_in_the_loop: Flag = Key(False, "the station publishes its own clicks (real "
                                            "hardware) instead of the graph emulating them")
    source_node: Optional[NodeName] = Key(
        None, "fully qualified name of the node that publishes the station's clicks (required "
              "with hardware_in_the_loop: clicks from any other node are refused)",
        examples=["/nyc_time_tagger"])


_ID = re.compile(STATION_ID_PATTERN)
_NODE = re.compile(NODE_NAME_PATTERN)


class StationError(ValueError):
    """A ground station value that cannot be used: ``field`` names it, ``reason`` says why."""

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


def _default(name: str):
    return Station.model_fields[name].default


@dataclass(frozen=True)
class GroundStation:
    """An optical ground station: position, telescope, detectors, noise and settings."""

    id: str
    latitude_deg: float
    longitude_deg: float
    # defaults: the schema's (:class:`Station`), the one home of every station default
    height_m: float = _default("height_m")
    telescope_radius_m: float = _default("telescope_radius_m")
    detector_efficiency: float = _default("detector_efficiency")
    background_rate_hz: float = _default("background_rate_hz")
    dark_count_rate_hz: float = _default("dark_count_rate_hz")
    elevation_mask_deg: float = _default("elevation_mask_deg")
    setting_angles_deg: tuple = DEFAULT_SETTING_ANGLES_DEG
    setting_probabilities: tuple = field(default=None)
    hardware_in_the_loop: bool = _default("hardware_in_the_loop")
    source_node: str = ""        # the node whose clicks are this station's (hardware only)

    def __post_init__(self):
        if self.setting_probabilities is None:
            n = len(self.setting_angles_deg)
            object.__setattr__(self, "setting_probabilities", tuple([1.0 / n] * n))

    def to_dict(self) -> dict:
        return asdict(self)


#: ``(min, max)`` of every scalar number of a station, from the config schema's station model.
_LIMITS = {name: field_range(Station, name)
           for name, f in Station.model_fields.items() if f.annotation is float}


def station_from_dict(d: dict) -> GroundStation:
    """Check every field of a station mapping and build the station (raises StationError)."""
    sid = d.get("id")
    if not isinstance(sid, str) or not _ID.match(sid):
        raise StationError("id", f"{sid!r} must start with a letter and use only letters, "
                           "digits and _ (at most 63 characters): it becomes part of topic names")
    kw = {"id": sid}
    for name, (lo, hi) in _LIMITS.items():
        if name not in d or d[name] is None:
            continue
        v = d[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise StationError(name, f"{v!r} is not a finite number")
        if not lo <= v <= hi:
            raise StationError(name, f"{v!r} is outside {lo:g}..{hi:g}")
        kw[name] = float(v)
    for name in ("latitude_deg", "longitude_deg"):
        if name not in kw:
            raise StationError(name, "is required")
    angles = d.get("setting_angles_deg")
    probs = d.get("setting_probabilities")
    if angles is not None and len(angles) > 16:
        raise StationError("setting_angles_deg", f"{len(angles)} angles: need 1..16")
    if probs is not None and len(probs) > 16:
        raise StationError("setting_probabilities", f"{len(probs)} entries: need 1..16")
    if angles is not None and len(angles) > 0:
        angles = tuple(float(a) for a in angles)
        if not all(math.isfinite(a) for a in angles):
            raise StationError("setting_angles_deg", f"{angles!r}: need 1..16 finite angles")
        kw["setting_angles_deg"] = angles
    n = len(kw.get("setting_angles_deg", DEFAULT_SETTING_ANGLES_DEG))
    if probs is not None and len(probs) > 0:
        probs = tuple(float(p) for p in probs)
        if len(probs) != n:
            raise StationError("setting_probabilities",
                               f"has {len(probs)} entries for {n} setting angles")
        if any(not math.isfinite(p) or p < 0 for p in probs) or abs(sum(probs) - 1.0) > 1e-6:
            raise StationError("setting_probabilities", f"{probs!r} must be >= 0 and sum to 1")
        kw["setting_probabilities"] = probs
    if "hardware_in_the_loop" in d and d["hardware_in_the_loop"] is not None:
        kw["hardware_in_the_loop"] = bool(d["hardware_in_the_loop"])
    source = d.get("source_node") or ""
    if source and (not isinstance(source, str) or len(source) > 255
                   or not _NODE.match(source) or not source.startswith("/")):
        raise StationError("source_node", f"{source!r} is not a fully qualified ROS node name "
                           "(/name or /namespace/name)")
    if kw.get("hardware_in_the_loop") and not source:
        raise StationError("source_node", "is required with hardware_in_the_loop: it names the "
                           "node whose clicks are the station's (fully qualified, e.g. "
                           "/nyc_tagger)")
    if source:
        kw["source_node"] = source
    return GroundStation(**kw)


class StationRegistry:
    """The live set of ground stations, in insertion order, with their ECEF positions cached."""

    def __init__(self, stations=()):
        self._stations: dict[str, GroundStation] = {}
        self.version = 0
        for st in stations:
            self.join(st)
        self._cache = None

    def join(self, station: GroundStation) -> None:
        """Add a station; raises StationError if its id is taken."""
        if station.id in self._stations:
            raise StationError("id", f"station {station.id!r} is already registered")
        self._stations[station.id] = station
        self.version += 1
        self._cache = None

    def leave(self, station_id: str) -> None:
        """Remove a station; raises StationError if it is not registered."""
        if station_id not in self._stations:
            raise StationError("id", f"station {station_id!r} is not registered")
        del self._stations[station_id]
        self.version += 1
        self._cache = None

    def __len__(self):
        return len(self._stations)

    def __iter__(self):
        return iter(self._stations.values())

    def __contains__(self, station_id):
        return station_id in self._stations

    def get(self, station_id: str) -> GroundStation | None:
        """The registered station of ``station_id``, or None."""
        return self._stations.get(station_id)

    @property
    def ids(self) -> list[str]:
        return list(self._stations)

    def arrays(self) -> dict:
        """Positions (n, 3) m, ENU bases (n, 3, 3), and per-station parameters as arrays."""
        if self._cache is None:
            st = list(self._stations.values())
            lat = np.radians([s.latitude_deg for s in st])
            lon = np.radians([s.longitude_deg for s in st])
            self._cache = {
                "position_m": geodetic_to_ecef(lat, lon, [s.height_m for s in st]).reshape(-1, 3),
                "enu": enu_basis(lat, lon).reshape(-1, 3, 3),
                "elevation_mask_rad": np.radians([s.elevation_mask_deg for s in st]),
                "telescope_radius_m": np.array([s.telescope_radius_m for s in st]),
                "detector_efficiency": np.array([s.detector_efficiency for s in st]),
            }
        return self._cache
