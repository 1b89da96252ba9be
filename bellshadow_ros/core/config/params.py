"""The configuration as ROS 2 parameters: which keys each node declares, their descriptors'
contents, and a config with parameter values put in (validated by the one schema).

A node declares every scalar key (and list of scalars) of the sections it reads, named by its
dotted key (``bell.n_runs``, ``time.time_scale``), with the key's description, unit, range and
choices; keys a node can change while it runs are in :data:`LIVE`, the rest are read-only.
Values given as parameters (``-p``, ``--params-file``) replace the config file's; the result is
checked as a file would be (:func:`with_parameters`). No rclpy here: ``nodes/common/params.py``
turns a :class:`ParamSpec` into a ``ParameterDescriptor``; ``bellshadow params CONFIG`` writes
the ``--params-file`` YAML of a config (:func:`params_file`).
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from typing import get_args, get_origin

import yaml

from ..fields import choices_of, item_model, unwrap, value_range
from ..shard import Shard
from .crossref import check_references
from .errors import ConfigError, shown_path
from .load import check_value
from .schema import Config

__all__ = ["LIVE", "NODE_SECTIONS", "ParamSpec", "params_file", "parameter_specs",
           "with_parameters"]

#: The config sections each node reads, hence declares as parameters.
NODE_SECTIONS = {
    "ephemeris": ("time", "ephemeris", "links", "hardware"),
    "link_emulator": ("link_emulator", "bell", "hardware", "ephemeris", "sources"),
    "coincidence": ("bell", "sources"),
    "bell_test": ("bell", "sources"),
    "shadow": ("shadow", "bell", "hardware", "sources"),
    "rerun_recorder": ("recorder", "shadow"),
    "markers": ("sources",),
}
#: Top-level keys a node declares too.
NODE_TOP_KEYS = {"ephemeris": ("shard",), "link_emulator": ("seed", "shard"),
                 "coincidence": ("seed", "shard"), "bell_test": ("shard",),
                 "shadow": ("seed", "shard"), "rerun_recorder": ("shard",),
                 "markers": ()}
#: Parameters a node applies while it runs; every other one is read-only (set at start).
#: ``ephemeris.rate_hz`` is not among them: the link nodes' window span follows it.
LIVE = {
    "ephemeris": ("time.time_scale", "time.clock_rate_hz", "time.duration_s"),
    "shadow": ("shadow.period_s", "shadow.reference_station"),
}
_UNIT = re.compile(r"\[([^\]]+)\]\s*$")
#: ROS 2 parameter types, as rcl_interfaces/ParameterType names them.
KINDS = ("bool", "integer", "double", "string", "string_array", "integer_array",
         "double_array")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``name`` (a dotted config key), ``kind`` (one of :data:`KINDS`), its
    ``value`` in the config, what it is (``description``, ``unit``, ``lo``..``hi``,
    ``choices``), whether it may be ``null`` in the config (then ``""`` here), and whether the
    node applies changes while it runs (``live``)."""

    name: str
    kind: str
    value: object
    description: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    choices: tuple | None = None
    nullable: bool = False
    live: bool = False

    def text(self) -> str:
        """The descriptor's description: what it is, its unit and range, read-only or not."""
        parts = [_UNIT.sub("", self.description).strip().rstrip(";")]
        if self.unit:
            parts.append(f"unit: {self.unit}")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.nullable:
            parts.append("'' for none")
        parts.append("applied while running" if self.live else
                     "read-only: set at start (--params-file, -p or config_file)")
        return "; ".join(parts)


def _kind(tp) -> str | None:
    base, _ = unwrap(tp)
    if get_origin(base) is list:
        inner = _kind(get_args(base)[0])
        return f"{inner}_array" if inner in ("string", "integer", "double") else None
    if item_model(base) is not None:
        return None
    if get_args(base) and all(isinstance(a, str) for a in get_args(base)):   # a Choice
        return "string"
    return {bool: "bool", int: "integer", float: "double", str: "string"}.get(base)


def _spec(dotted: str, field, value, live: bool) -> ParamSpec | None:
    kind = _kind(field.annotation)
    if kind is None:
        return None
    lo, hi = value_range(field.annotation, field.metadata)
    unit = _UNIT.search(field.description or "")
    nullable = type(None) in get_args(field.annotation)
    if value is None:
        value = ""
    elif isinstance(value, Shard):     # a typed value: its text, as the parameter is given
        value = str(value)
    return ParamSpec(dotted, kind, value, field.description or "", unit.group(1) if unit else "",
                     lo, hi, choices_of(field.annotation), nullable, live)


def parameter_specs(cfg: dict, node: str) -> list[ParamSpec]:
    """The parameters node ``node`` (a launcher node name) declares, with the values of
    ``cfg`` (a loaded config)."""
    live = set(LIVE.get(node, ()))
    out = []
    for key in NODE_TOP_KEYS[node]:
        spec = _spec(key, Config.model_fields[key], cfg[key], key in live)
        if spec is not None:
            out.append(spec)
    for section in NODE_SECTIONS[node]:
        model = item_model(Config.model_fields[section].annotation)
        for name, field in model.model_fields.items():
            dotted = f"{section}.{name}"
            spec = _spec(dotted, field, cfg[section][name], dotted in live)
            if spec is not None:
                out.append(spec)
    return out


def with_parameters(cfg: dict, values: dict) -> dict:
    """``cfg`` with the parameter ``values`` (dotted key -> value) put in, each value checked
    against the schema and the whole checked for cross-references as a file is; a
    :class:`ConfigError` names the parameter (``parameter bell.n_runs: 1 is below the
    minimum 2``)."""
    out = copy.deepcopy(cfg)
    for dotted, value in values.items():
        section, _, name = dotted.rpartition(".")
        field = (Config.model_fields[dotted] if not section else
                 item_model(Config.model_fields[section].annotation).model_fields[name])
        if value == "" and type(None) in get_args(field.annotation):
            value = None
        if value is not None:
            value = check_value(dotted, list(value) if isinstance(value, tuple) else value,
                                name=f"parameter {dotted}")
        if section:
            out[section][name] = value
        else:
            out[dotted] = value
    if values:
        try:
            check_references(out, shown_path(cfg["_path"]))
        except ConfigError as e:
            raise ConfigError(f"{e} (with parameters {', '.join(sorted(values))})") from None
    return out


def _nested(specs) -> dict:
    out = {}
    for s in specs:
        if isinstance(s.value, (list, tuple)) and not s.value:
            continue           # a ROS parameter file cannot type an empty list
        *path, last = s.name.split(".")
        d = out
        for p in path:
            d = d.setdefault(p, {})
        d[last] = list(s.value) if isinstance(s.value, (list, tuple)) else s.value
    return out


def params_file(cfg: dict, nodes=None, namespace: str = "/") -> str:
    """The ``--params-file`` YAML of ``cfg`` for ``nodes`` (default: ``launch.nodes``): each
    node's declared parameters with the config's values, ``config_file`` the config's path.
    Node keys are fully qualified in ``namespace``."""
    ns = "/" + namespace.strip("/")
    doc = {}
    for node in nodes or cfg["launch"]["nodes"]:
        params = {"config_file": cfg["_path"]}
        params.update(_nested(parameter_specs(cfg, node)))
        key = f"{ns.rstrip('/')}/{node}"
        doc[key] = {"ros__parameters": params}
    head = ("# ROS 2 parameters of the bellshadow nodes (bellshadow params); pass with\n"
            "#   --ros-args --params-file THIS.yaml\n"
            "# Values here replace the config file's; read-only ones apply at start. Empty\n"
            "# lists are left out (a parameter file cannot type them): the file's apply.\n")
    return head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=100)
