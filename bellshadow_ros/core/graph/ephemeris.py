"""The ephemeris model: a constellation, a station registry and a link model from one config.

This is everything the ephemeris node computes, usable without ROS:

>>> model = EphemerisModel.from_config(load_config("config/default.yaml"))
>>> state, links = model.at_unix_ns(model.start_unix_ns)
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import ConfigError
from ..earth.orbits import (
    Constellation,
    ConstellationState,
    OrbitError,
    load_tle_file,
    polar_ring,
    walker,
)
from ..earth.stations import StationRegistry, station_from_dict
from ..earth.time import TimeError, skyfield_time, utc_to_unix_ns
from ..physics.channel import hardware_from_config
from .links import LinkModel, LinkSet


def satellites_from_config(cfg: dict) -> list:
    """Every satellite the ``constellation`` section names: TLE files first, then synthetic."""
    path = cfg.get("_path", "config")
    sats = []
    for i, tle in enumerate(cfg["constellation"]["tle_files"]):
        try:
            sats += load_tle_file(tle)
        except OrbitError as e:
            raise ConfigError(f"{path}: constellation.tle_files[{i}]: {e}") from None
    start = cfg["time"]["start_utc"]
    for i, spec in enumerate(cfg["constellation"]["synthetic"]):
        key = f"constellation.synthetic[{i}]"
        epoch = spec["epoch_utc"] or start
        prefix = spec["id_prefix"]
        try:
            if spec["kind"] == "polar_ring":
                sats += polar_ring(spec["n_satellites"], spec["altitude_m"], epoch,
                                   spec["inclination_deg"], spec["raan_deg"], spec["phase_deg"],
                                   id_prefix=prefix or ("ring" if i == 0 else f"ring{i}"),
                                   first_satnum=90000 + 1000 * i)
            else:
                if spec["total"] is None or spec["planes"] is None:
                    raise OrbitError("total and planes are required for a Walker pattern")
                sats += walker(spec["kind"].split("_")[1], spec["total"], spec["planes"],
                               spec["phasing"], spec["altitude_m"], spec["inclination_deg"],
                               epoch, spec["raan_deg"], spec["phase_deg"],
                               id_prefix=prefix or ("walker" if i == 0 else f"walker{i}"),
                               first_satnum=90000 + 1000 * i)
        except OrbitError as e:
            raise ConfigError(f"{path}: {key}: {e}") from None
    keep = cfg["constellation"]["ids"]
    if keep:
        known = {s.id for s in sats}
        missing = [k for k in keep if k not in known]
        if missing:
            raise ConfigError(f"{path}: constellation.ids: unknown satellite ids {missing}")
        sats = [s for s in sats if s.id in keep]
    if not sats:
        raise ConfigError(f"{path}: constellation: no satellites (give tle_files or synthetic)")
    ids = [s.id for s in sats]
    dup = sorted({x for x in ids if ids.count(x) > 1})
    if dup:
        raise ConfigError(f"{path}: constellation: duplicate satellite ids {dup}")
    return sats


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
