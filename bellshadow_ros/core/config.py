"""Project configuration: one YAML file, validated at load against a declared schema.

Every key has a type, a default, a range where one makes sense, and a unit in its name.
Unknown keys, wrong types and out-of-range values are refused with a :class:`ConfigError`
that names the file and the dotted key (``config/default.yaml: ground_stations[2].latitude_deg:
95.0 is above the maximum 90``). :func:`load_config` returns plain dicts with every default
filled in, and paths (TLE files, station lists) made absolute relative to the config file.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import yaml


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Field:
    """One scalar or list key: ``kind`` in bool, int, float, str, path, list[float], list[str]."""

    kind: str
    default: Any = None
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    required: bool = False
    doc: str = ""


@dataclass(frozen=True)
class ListOf:
    """A list of mappings, each validated against ``schema``."""

    schema: dict
    default: tuple = ()
    doc: str = ""


def _f(kind, default=None, **kw) -> Field:
    return Field(kind, default, **kw)


# Ground station keys: the GroundStation message, field for field.
STATION_SCHEMA = {
    "id": _f("str", required=True, doc="unique id, letters, digits and _"),
    "latitude_deg": _f("float", required=True, min=-90.0, max=90.0),
    "longitude_deg": _f("float", required=True, min=-180.0, max=180.0),
    "height_m": _f("float", 0.0, min=-500.0, max=10000.0),
    "telescope_radius_m": _f("float", 0.60, min=1e-3, max=10.0),
    "detector_efficiency": _f("float", 0.5, min=0.0, max=1.0),
    "background_rate_hz": _f("float", 1e3, min=0.0, max=1e9),
    "dark_count_rate_hz": _f("float", 1e2, min=0.0, max=1e9),
    "elevation_mask_deg": _f("float", 0.0, min=-5.0, max=90.0),
    "setting_angles_deg": _f("list[float]", None, doc="analyser angles; default: the Bell party B set"),
    "setting_probabilities": _f("list[float]", None, min=0.0, max=1.0),
    "hardware_in_the_loop": _f("bool", False),
}

SYNTHETIC_SCHEMA = {
    "kind": _f("str", required=True, choices=("polar_ring", "walker_delta", "walker_star")),
    "n_satellites": _f("int", 1, min=1, max=10000, doc="polar_ring only"),
    "total": _f("int", None, min=1, max=100000, doc="walker: T"),
    "planes": _f("int", None, min=1, max=1000, doc="walker: P"),
    "phasing": _f("int", 0, min=0, max=1000, doc="walker: F"),
    "altitude_m": _f("float", 500e3, min=100e3, max=50000e3),
    "inclination_deg": _f("float", 90.0, min=0.0, max=180.0),
    "raan_deg": _f("float", 0.0, min=-360.0, max=360.0),
    "phase_deg": _f("float", 0.0, min=-360.0, max=360.0),
    "epoch_utc": _f("str", None, doc="element-set epoch; default: time.start_utc"),
    "id_prefix": _f("str", None),
}

SCHEMA = {
    "seed": _f("int", 20261212, min=0, max=2**63 - 1, doc="seeds every random generator"),
    "time": {
        "start_utc": _f("str", "2026-06-21T00:00:00Z", doc="sim time at start"),
        "time_scale": _f("float", 1.0, min=1e-3, max=1e5, doc="sim seconds per wall second"),
        "duration_s": _f("float", 0.0, min=0.0, max=1e9, doc="sim seconds to run; 0: unbounded"),
        "clock_rate_hz": _f("float", 50.0, min=1.0, max=1000.0, doc="/clock publications per wall second"),
    },
    "constellation": {
        "tle_files": _f("list[path]", []),
        "synthetic": ListOf(SYNTHETIC_SCHEMA),
        "ids": _f("list[str]", [], doc="keep only these satellite ids (empty: all)"),
    },
    "hardware": {
        "wavelength_m": _f("float", 810e-9, min=1e-7, max=1e-5),
        "sat_telescope_radius_m": _f("float", 0.10, min=1e-3, max=10.0),
        "sat_detector_efficiency": _f("float", 0.5, min=0.0, max=1.0),
        "sat_dark_count_rate_hz": _f("float", 1e2, min=0.0, max=1e9),
        "sat_background_rate_hz": _f("float", 0.0, min=0.0, max=1e9, doc="at a receiving satellite telescope"),
        "source_rate_hz": _f("float", 1e7, min=0.0, max=1e12),
        "eta_zenith": _f("float", 0.5, min=0.0, max=1.0, doc="atmospheric transmittance at zenith"),
        "air_mass": _f("str", "secz", choices=("secz", "kasten_young")),
    },
    "links": {
        "space_links": _f("bool", False, doc="also publish satellite-satellite links"),
        "atmosphere_margin_m": _f("float", 100e3, min=0.0, max=1000e3),
    },
    "ephemeris": {
        "rate_hz": _f("float", 1.0, min=1e-3, max=100.0, doc="publications per sim second"),
    },
    "station_defaults": {k: v for k, v in STATION_SCHEMA.items()
                         if k not in ("id", "latitude_deg", "longitude_deg")},
    "ground_stations": ListOf(STATION_SCHEMA, doc="stations, or load them from ground_stations_file"),
    "ground_stations_file": _f("path", None),
    "launch": {
        "nodes": _f("list[str]", ["ephemeris"], doc="nodes the launcher starts, in order"),
    },
    # --- Bell tests (contract section 4); used by link_emulator, coincidence, bell_test, shadow.
    "bell": {
        "t_acq_s": _f("float", 1e-3, min=1e-6, max=10.0, doc="acquisition window of one run"),
        "n_runs": _f("int", 30, min=2, max=100000, doc="runs per test"),
        "n_sigma": _f("float", 1.0, min=0.0, max=100.0, doc="verdict: S_mean - n sigma >= 2"),
        "coincidence_window_s": _f("float", 1e-9, min=1e-12, max=1e-3, doc="tau_c"),
        "accidental_model": _f("str", "physical", choices=("physical", "paper")),
        "key_settings": _f("bool", True, doc="QKD: key settings {0, 45} deg at both ends"),
        "publish_stride_runs": _f("int", 0, min=0, max=100000,
                                  doc="bell_test: publish a test every this many runs; 0: n_runs"),
        "max_clicks_per_window": _f("int", 10_000_000, min=1, max=1_000_000_000,
                                    doc="clicks or counts per window above this are refused"),
    },
    # --- link_emulator node (issue: the live link graph). Keys owned by that node.
    "link_emulator": {
        "satellite_ids": _f("list[str]", [], doc="this emulator's share; empty: all"),
        "click_links": _f("list[str]", [], doc="link ids simulated at click level"),
        "scenario": _f("str", "single_downlink",
                       choices=("single_downlink", "single_uplink", "double_downlink", "swap")),
        "double_downlink_pairs": _f("list[str]", [], doc="station pairs 'a:b' for double downlinks"),
        "swap_probability": _f("float", 0.9, min=0.0, max=1.0),
        "swap_pairs": _f("list[str]", [], doc="station pairs 'a:b' for swapped downlinks"),
        "uplink_stations": _f("list[str]", [], doc="stations whose single links are uplinks"),
        "test_period_s": _f("float", 1.0, min=0.0, max=1e6,
                            doc="sim s between Bell tests (n_runs windows each); 0: every window"),
        "max_windows_per_tick": _f("int", 2000, min=1, max=10_000_000,
                                   doc="windows emulated per processing step before yielding"),
    },
    # --- shadow node (issue: Bell shadows). Keys owned by that node.
    "shadow": {
        "grid_step_deg": _f("float", 1.0, min=0.05, max=10.0),
        "grid_kind": _f("str", "latlon", choices=("latlon", "equal_area")),
        "period_s": _f("float", 10.0, min=0.01, max=1e6, doc="sim seconds between shadows"),
        "scenarios": _f("list[str]", ["single_downlink"],
                        choices=("single_downlink", "single_uplink", "double_downlink", "swap",
                                 "qber", "qcs_precision", "qcs_secure", "constellation")),
        "reference_station": _f("str", "subsatellite", doc="double downlink / swap reference"),
        "swap_probability": _f("float", 0.9, min=0.0, max=1.0, doc="p_sw per swap"),
        "qber_max": _f("float", 0.11, min=0.0, max=0.5, doc="QBER shadow: QBER below this"),
        "qber_min_key_coincidences": _f("int", 1, min=1, max=2**31,
                                        doc="QBER shadow: key-basis coincidences it needs"),
        "qcs_n_min": _f("float", 30.0, min=1.0, max=1e9, doc="QCS: minimum mean pairs N_min"),
        "qcs_target_s": _f("float", 1e-9, min=1e-15, max=1.0, doc="QCS: precision target t_bin"),
        "max_elements": _f("int", 4194304, min=1024, max=2**31, doc="table entries per chunk"),
        "skip_below_probability": _f("float", 1e-12, min=0.0, max=1e-3,
                                     doc="cells that provably pass with less are not sampled"),
        "pairs_per_task": _f("int", 4096, min=64, max=2**31,
                             doc="(satellite, cell) pairs per task, each with its own generator"),
        "workers": _f("int", 1, min=1, max=256,
                      doc="processes a snapshot's tasks run in (same shadows for any number)"),
    },
    # --- rerun_recorder node (issue: live shadows in Rerun). Keys owned by that node.
    "recorder": {
        "mode": _f("str", "auto", choices=("auto", "spawn", "connect", "serve", "save")),
        "rrd_path": _f("str", "out/bellshadow.rrd"),
        "connect_url": _f("str", "rerun+http://127.0.0.1:9876/proxy"),
        "grpc_port": _f("int", 9876, min=1, max=65535),
        "web_port": _f("int", 9090, min=1, max=65535),
        "mcap_path": _f("str", None, doc="also record the graph's topics to this MCAP file"),
        "track_s": _f("float", 5700.0, min=0.0, max=1e6, doc="sim seconds of past orbit track"),
        "track_step_s": _f("float", 30.0, min=0.1, max=1e5,
                           doc="sim seconds between kept orbit-track points"),
    },
}


def _where(path: str, key: str) -> str:
    return f"{path}: {key}" if key else path


def _check_scalar(value, spec: Field, path: str, key: str, base_dir: str):
    kind = spec.kind
    if kind.startswith("list["):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{_where(path, key)}: expected a list, got {type(value).__name__}")
        item = Field(kind[5:-1], min=spec.min, max=spec.max, choices=spec.choices)
        return [_check_scalar(v, item, path, f"{key}[{i}]", base_dir) for i, v in enumerate(value)]
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{_where(path, key)}: expected true or false, got {value!r}")
        return value
    if kind in ("str", "path"):
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{_where(path, key)}: expected a non-empty string, got {value!r}")
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"{_where(path, key)}: {value!r} is not one of {', '.join(spec.choices)}")
        if kind == "path":
            return value if os.path.isabs(value) else os.path.normpath(os.path.join(base_dir, value))
        return value
    if kind in ("int", "float"):
        if isinstance(value, str):  # YAML 1.1 reads 1.0e7 (no exponent sign) as a string
            try:
                value = float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{_where(path, key)}: expected a number, got {value!r}")
        if kind == "int" and not float(value).is_integer():
            raise ConfigError(f"{_where(path, key)}: expected a whole number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{_where(path, key)}: {value!r} is not a finite number")
        if spec.min is not None and value < spec.min:
            raise ConfigError(f"{_where(path, key)}: {value!r} is below the minimum {spec.min:g}")
        if spec.max is not None and value > spec.max:
            raise ConfigError(f"{_where(path, key)}: {value!r} is above the maximum {spec.max:g}")
        return int(value) if kind == "int" else float(value)
    raise AssertionError(kind)


def validate(data, schema: dict, path: str, prefix: str = "", base_dir: str = ".",
             defaults: dict | None = None) -> dict:
    """Check a mapping against ``schema``; return it with defaults filled in."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{_where(path, prefix)}: expected a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(schema))
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else str(unknown[0])
        raise ConfigError(f"{path}: {key}: unknown key (known: {', '.join(sorted(schema))})")
    out = {}
    for name, spec in schema.items():
        key = f"{prefix}.{name}" if prefix else name
        if isinstance(spec, dict):
            out[name] = validate(data.get(name), spec, path, key, base_dir)
        elif isinstance(spec, ListOf):
            items = data.get(name, list(spec.default))
            if not isinstance(items, list):
                raise ConfigError(f"{path}: {key}: expected a list, got {type(items).__name__}")
            out[name] = [validate(item, spec.schema, path, f"{key}[{i}]", base_dir, defaults)
                         for i, item in enumerate(items)]
        elif name in data and data[name] is not None:
            out[name] = _check_scalar(data[name], spec, path, key, base_dir)
        elif defaults is not None and name in defaults:
            out[name] = defaults[name]
        elif spec.required:
            raise ConfigError(f"{path}: {key}: required key is missing")
        else:
            out[name] = list(spec.default) if isinstance(spec.default, list) else spec.default
    return out


def read_yaml(path: str):
    """Parse a YAML file; errors name the file and the line."""
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.safe_load(f)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        raise ConfigError(f"{path}{line}: not valid YAML: {getattr(e, 'problem', e)}") from None


def _validate_stations(items, path: str, base: str, defaults: dict) -> list[dict]:
    from .stations import StationError, station_from_dict
    if items is None:
        items = []
    if not isinstance(items, list):
        raise ConfigError(f"{path}: ground_stations: expected a list, got {type(items).__name__}")
    out = []
    for i, item in enumerate(items):
        key = f"ground_stations[{i}]"
        d = validate(item, STATION_SCHEMA, path, key, base, defaults)
        try:
            station_from_dict(d)
        except StationError as e:
            raise ConfigError(f"{path}: {key}.{e.field}: {e.reason}") from None
        d["_source"] = f"{path}: {key}"
        out.append(d)
    return out


def load_config(path: str) -> dict:
    """Load and validate a project configuration file (see ``config/default.yaml``).

    Ground stations come from ``ground_stations_file`` (a YAML file with a ``ground_stations``
    list) followed by the inline ``ground_stations``; ``station_defaults`` fill their missing
    keys. Station ids must be unique across both.
    """
    path = os.path.abspath(path)
    base = os.path.dirname(path)
    raw = read_yaml(path)
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(raw).__name__}")
    raw = dict(raw)
    inline = raw.pop("ground_stations", None)
    schema = {k: v for k, v in SCHEMA.items() if k != "ground_stations"}
    cfg = validate(raw, schema, path, base_dir=base)
    defaults = cfg["station_defaults"]
    stations = []
    if cfg["ground_stations_file"]:
        gs_path = cfg["ground_stations_file"]
        gs_raw = read_yaml(gs_path)
        if not isinstance(gs_raw, dict) or set(gs_raw) - {"ground_stations"}:
            raise ConfigError(f"{gs_path}: expected a mapping with the single key ground_stations")
        stations += _validate_stations(gs_raw.get("ground_stations"), gs_path,
                                       os.path.dirname(gs_path), defaults)
    stations += _validate_stations(inline, path, base, defaults)
    seen = {}
    for st in stations:
        if st["id"] in seen:
            raise ConfigError(f"{st['_source']}.id: duplicate station id {st['id']!r} "
                              f"(first at {seen[st['id']]})")
        seen[st["id"]] = st["_source"]
    cfg["ground_stations"] = stations
    cfg["_path"] = path
    return cfg
