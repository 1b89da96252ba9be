"""Loading a configuration file against the schema, and checking single values."""

from __future__ import annotations

import functools
import os
from typing import Annotated, Any

import yaml
from pydantic import TypeAdapter, ValidationError

from ..earth.stations import StationError, station_from_dict
from ..fields import item_model, unwrap
from .errors import ConfigError, first_error
from .schema import Config, Station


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


def _validate(model, data, path: str, base_dir: str, prefix: str = "") -> dict:
    try:
        return model.model_validate(data, context={"base_dir": base_dir}).model_dump()
    except ValidationError as e:
        raise ConfigError(f"{path}: {first_error(e, model, prefix)}") from None


def _validate_stations(items, path: str, defaults: dict) -> list[dict]:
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
        d = _validate(Station, {**defaults, **given}, path, os.path.dirname(path), key)
        try:
            station_from_dict(d)
        except StationError as e:
            raise ConfigError(f"{path}: {key}.{e.field}: {e.reason}") from None
        d["_source"] = f"{path}: {key}"
        out.append(d)
    return out


def load_config(path: str) -> dict:
    """Load and validate a project configuration file (see ``config/default.yaml``).

    Returns plain dicts and lists with every default filled in (:class:`.schema.Config`),
    paths made absolute relative to the file, and ``_path``. Ground stations come from
    ``ground_stations_file`` (a YAML file with a ``ground_stations`` list) followed by the
    inline ``ground_stations``; ``station_defaults`` fill their missing keys, each gets a
    ``_source``. Station ids must be unique across both.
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
    cfg = _validate(Config, raw, path, base)
    defaults = cfg["station_defaults"]
    stations = []
    if cfg["ground_stations_file"]:
        gs_path = cfg["ground_stations_file"]
        gs_raw = read_yaml(gs_path)
        if not isinstance(gs_raw, dict) or set(gs_raw) - {"ground_stations"}:
            raise ConfigError(f"{gs_path}: expected a mapping with the single key ground_stations")
        stations += _validate_stations(gs_raw.get("ground_stations"), gs_path, defaults)
    stations += _validate_stations(inline, path, defaults)
    seen = {}
    for st in stations:
        if st["id"] in seen:
            raise ConfigError(f"{st['_source']}.id: duplicate station id {st['id']!r} "
                              f"(first at {seen[st['id']]})")
        seen[st["id"]] = st["_source"]
    cfg["ground_stations"] = stations
    cfg["_path"] = path
    return cfg


@functools.lru_cache(maxsize=None)
def _adapter(dotted_key: str) -> tuple[TypeAdapter, Any]:
    tp, field = Config, None
    for part in dotted_key.split("."):
        model = item_model(tp)
        field = model.model_fields.get(part) if model is not None else None
        if field is None:
            known = ", ".join(sorted(model.model_fields)) if model is not None else "none"
            raise KeyError(f"{dotted_key}: no such configuration key (known at {part!r}: {known})")
        tp = field.annotation
    annotated = Annotated[(field.annotation, *field.metadata)] if field.metadata else tp
    return TypeAdapter(annotated), annotated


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
