"""Loading a configuration file against the schema, and checking single values.

A file goes through three stages, each refusing with a one-line :class:`ConfigError` that
starts with the file's path: reading and parsing (:mod:`.yamlread`: size, encoding, aliases,
depth), the schema (:mod:`.schema`: every key on its own), the cross-references
(:mod:`.crossref`: keys that name stations, satellites, nodes...).
"""

from __future__ import annotations

import functools
import os
from typing import Any

from pydantic import TypeAdapter, ValidationError

from ..earth.orbits import read_text_file
from ..earth.stations import StationError, station_from_dict
from ..fields import clip, field_adapter, item_model, unwrap
from .crossref import check_references
from .errors import ConfigError, first_error, shown_path
from .limits import MAX_CONFIG_BYTES
from .schema import Config, Station
from .yamlread import parse_yaml, read_yaml

__all__ = ["check_value", "load_config", "read_yaml"]


def _validate(model, data, path: str, base_dir: str, prefix: str = "") -> dict:
    try:
        return model.model_validate(data, context={"base_dir": base_dir}).model_dump()
    except ValidationError as e:
        raise ConfigError(f"{path}: {first_error(e, model, prefix)}") from None


def _validate_stations(items, path: str, defaults: dict, base: str) -> list[dict]:
    if items is None:
        items = []
    if not isinstance(items, list):
        raise ConfigError(f"{path}: ground_stations: expected a list, got {type(items).__name__}")
    out = []
    for i, item in enumerate(items):
        key = f"ground_stations[{i}]"
        if item is None:
            item = {}
        if not isinstance(item, dict):
            raise ConfigError(f"{path}: {key}: expected a mapping, got {type(item).__name__}")
        given = {k: v for k, v in item.items() if v is not None}
        d = _validate(Station, {**defaults, **given}, path, base, key)
        try:
            station_from_dict(d)
        except StationError as e:
            raise ConfigError(f"{path}: {key}.{e.field}: {clip(e.reason, 200)}") from None
        d["_source"] = f"{path}: {key}"
        out.append(d)
    return out


def load_config(path: str) -> dict:
    """Load and validate a project configuration file (see ``config/default.yaml``).

    Returns plain dicts and lists with every default filled in (:class:`.schema.Config`),
    paths made absolute relative to the file, and ``_path``. Ground stations come from
    ``ground_stations_file`` (a YAML file with a ``ground_stations`` list) followed by the
    inline ``ground_stations``; ``station_defaults`` fill their missing keys, each gets a
    ``_source``. Station ids must be unique across both. Then the keys that name others
    (stations, satellites, nodes, the grid, the schedule) are checked against them
    (:func:`.crossref.check_references`).
    """
    path = os.path.abspath(path)
    base = os.path.dirname(path)
    raw = read_yaml(path)
    where = shown_path(path)   # the path as messages show it
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping at the top level, got "
                          f"{type(raw).__name__}")
    raw = dict(raw)
    inline = raw.pop("ground_stations", None)
    cfg = _validate(Config, raw, where, base)
    defaults = cfg["station_defaults"]
    stations = []
    if cfg["ground_stations_file"]:
        gs_path = cfg["ground_stations_file"]
        try:
            text = read_text_file(gs_path, MAX_CONFIG_BYTES, ConfigError)
        except ConfigError as e:   # no file to name in the message: name the key
            raise ConfigError(f"{where}: ground_stations_file: {e}") from None
        gs_where = shown_path(gs_path)
        gs_raw = parse_yaml(text, gs_where)
        if not isinstance(gs_raw, dict) or set(gs_raw) - {"ground_stations"}:
            raise ConfigError(f"{gs_where}: expected a mapping with the single key "
                              "ground_stations")
        stations += _validate_stations(gs_raw.get("ground_stations"), gs_where, defaults,
                                       os.path.dirname(gs_path))
    stations += _validate_stations(inline, where, defaults, base)
    seen = {}
    for st in stations:
        if st["id"] in seen:
            raise ConfigError(f"{st['_source']}.id: duplicate station id {st['id']!r} "
                              f"(first at {seen[st['id']]})")
        seen[st["id"]] = st["_source"]
    cfg["ground_stations"] = stations
    cfg["_path"] = path
    check_references(cfg, where)
    return cfg


@functools.lru_cache(maxsize=None)
def _adapter(dotted_key: str) -> tuple[TypeAdapter, Any]:
    tp = Config
    for part in dotted_key.split("."):
        model = item_model(tp)
        field = model.model_fields.get(part) if model is not None else None
        if field is None:
            known = ", ".join(sorted(model.model_fields)) if model is not None else "none"
            raise KeyError(f"{dotted_key}: no such configuration key (known at {part!r}: {known})")
        tp = field.annotation
    return field_adapter(model, part)


def check_value(dotted_key: str, value, name: str | None = None):
    """Validate one value against the schema of ``dotted_key`` (e.g. ``"bell.t_acq_s"``,
    ``"station_defaults.background_rate_hz"``, ``"shadow.scenarios"``); return it converted
    (a whole number as ``int``, a section as a dict with its defaults).

    Raises :class:`ConfigError` (a ValueError) worded like a file's errors but naming ``name``
    (default: the key's last part), e.g. ``t_acq_s: -1.0 is below the minimum 1e-06``.
    An unknown ``dotted_key`` raises KeyError (a programming error, not bad input).
    """
    adapter, tp = _adapter(dotted_key)
    if name is None:
        name = dotted_key.rsplit(".", 1)[-1]
    try:
        out = adapter.validate_python(value)
    except ValidationError as e:
        raise ConfigError(first_error(e, tp, name)) from None
    inner, _ = unwrap(tp)
    return adapter.dump_python(out) if item_model(inner) is not None else out
