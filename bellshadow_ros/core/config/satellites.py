"""The satellites a config names: its ``constellation`` section's TLE files and synthetic
patterns, read and built, with errors naming the file and the key. Config reads it to check
the satellite ids the link emulator names; the live graph builds its constellation from it.
"""

from __future__ import annotations

from ..earth.orbits import OrbitError, load_tle_file, polar_ring, walker
from .errors import ConfigError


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
