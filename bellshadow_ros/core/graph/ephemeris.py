"""The ephemeris model: a constellation, a station registry and a link model from one config.

This is everything the ephemeris node computes, usable without ROS:

>>> model = EphemerisModel.from_config(load_config("config/default.yaml"))
>>> state, links = model.at_unix_ns(model.start_unix_ns)
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import ConfigError
from ..config.satellites import satellites_from_config
from ..earth.orbits import Constellation, ConstellationState
from ..earth.stations import StationRegistry, station_from_dict
from ..earth.time import TimeError, skyfield_time, utc_to_unix_ns
from ..physics.channel import hardware_from_config
from .links import LinkModel, LinkSet


@dataclass
class EphemerisModel:
    """Constellation + stations + link model, evaluated at sim instants."""

    constellation: Constellation
    registry: StationRegistry
    link_model: LinkModel
    start_utc: str
    start_unix_ns: int

    @classmethod
    def from_config(cls, cfg: dict) -> "EphemerisModel":
        path = cfg.get("_path", "config")
        try:
            start_ns = utc_to_unix_ns(cfg["time"]["start_utc"], "time.start_utc")
        except TimeError as e:
            raise ConfigError(f"{path}: {e}") from None
        sats = satellites_from_config(cfg)
        registry = StationRegistry(station_from_dict(d) for d in cfg["ground_stations"])
        links = LinkModel(hardware_from_config(cfg), cfg["links"]["space_links"],
                          cfg["links"]["atmosphere_margin_m"])
        return cls(Constellation(sats), registry, links, cfg["time"]["start_utc"],
                   start_ns)

    def time_of(self, unix_ns):
        """Skyfield Time of integer nanoseconds since the Unix epoch (scalar or array)."""
        return skyfield_time(unix_ns)

    def at_unix_ns(self, unix_ns: int) -> tuple[ConstellationState, LinkSet]:
        state = self.constellation.at(self.time_of(unix_ns))
        return state, self.link_model.compute(state, self.registry)
