"""Parameter descriptors, the project config a node loads at start-up, and that config's keys
as declared parameters (:class:`ConfigParameters`)."""

from __future__ import annotations

import math

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.parameter import Parameter

from ...core.config import ConfigError, load_config
from ...core.config.params import ParamSpec, parameter_specs, with_parameters
from ...core.graph.schedule import schedule_from_config

_TYPES = {"bool": ParameterType.PARAMETER_BOOL, "integer": ParameterType.PARAMETER_INTEGER,
          "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING,
          "string_array": ParameterType.PARAMETER_STRING_ARRAY,
          "integer_array": ParameterType.PARAMETER_INTEGER_ARRAY,
          "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY}
_EMPTY = {"string_array": Parameter.Type.STRING_ARRAY,
          "integer_array": Parameter.Type.INTEGER_ARRAY,
          "double_array": Parameter.Type.DOUBLE_ARRAY}
#: rclpy's integer range is int64; wider schema bounds are clipped to it.
_INT64 = (-2**63, 2**63 - 1)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a config key: type, description (unit, choices), range,
    read-only unless the node applies it while running."""
    d = ParameterDescriptor(type=_TYPES[spec.kind], description=spec.text(),
                            read_only=not spec.live)
    if spec.choices:
        d.additional_constraints = "one of " + ", ".join(spec.choices)
    if spec.kind in ("double", "double_array") and spec.lo is not None and spec.hi is not None \
            and math.isfinite(spec.lo) and math.isfinite(spec.hi):
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi))]
    elif spec.kind in ("integer", "integer_array") and spec.lo is not None \
            and spec.hi is not None:
        d.integer_range = [IntegerRange(from_value=max(int(spec.lo), _INT64[0]),
                                        to_value=min(int(spec.hi), _INT64[1]), step=1)]
    return d


class ConfigParameters:
    """The keys of a node's config sections as declared parameters (``bell.n_runs``, ...).

    At start, values given with ``-p`` or ``--params-file`` replace the file's and the result
    is validated as a file is: :attr:`cfg` is what the node runs on, and a refused value stops
    the start-up with a :class:`ConfigError` naming the parameter. While it runs, a change of a
    live parameter (:data:`core.config.params.LIVE`) is validated on set (the schema, then
    ``check(name, value)`` -> reason or None) and handed to ``apply(name, value)`` after it is
    set; the others are read-only."""

    def __init__(self, node, cfg: dict, kind: str, check=None, apply=None):
        self._node, self._check, self._apply = node, check, apply
        self.specs = {s.name: s for s in parameter_specs(cfg, kind)}
        given = {}
        for s in self.specs.values():
            value = s.value
            if isinstance(value, list) and not value:
                value = _EMPTY[s.kind]          # typed; "not set" unless given
            try:
                node.declare_parameter(s.name, value, descriptor(s))
                got = node.get_parameter(s.name).value
            except ParameterUninitializedException:
                continue                         # an empty list, not given
            except (InvalidParameterTypeException, InvalidParameterValueException) as e:
                raise ConfigError(f"{node.get_name()}: parameter {s.name}: "
                                  f"{_first_line(e)}") from None
            if isinstance(got, (list, tuple)) or type(got).__name__ == "array":
                got = list(got)
            if _differs(got, s.value):
                given[s.name] = got
        self.cfg = with_parameters(cfg, given)
        self.given = sorted(given)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._on_post_set)

    def _on_set(self, params) -> SetParametersResult:
        for p in params:
            spec = self.specs.get(p.name)
            if spec is None or not spec.live:
                continue                         # not ours, or read-only (rclpy refuses it)
            try:
                with_parameters(self.cfg, {p.name: p.value})
            except ConfigError as e:
                return SetParametersResult(successful=False, reason=str(e).split(": ", 1)[-1])
            why = self._check(p.name, p.value) if self._check else None
            if why:
                return SetParametersResult(successful=False, reason=f"{p.name}: {why}")
        return SetParametersResult(successful=True)

    def _on_post_set(self, params) -> None:
        for p in params:
            spec = self.specs.get(p.name)
            if spec is None or not spec.live:
                continue
            self.cfg = with_parameters(self.cfg, {p.name: p.value})
            if self._apply:
                self._apply(p.name, p.value)
            self._node.get_logger().info(f"parameter {p.name} set to {p.value!r}: applied")


def _differs(got, want) -> bool:
    if isinstance(want, list) or isinstance(got, (list, tuple)):
        return list(got) != list(want or [])
    if want is None:
        return got != ""
    return got != want


def _first_line(e: Exception) -> str:
    """rclpy's reason, without its wrapping (``Invalid parameter value (1) for parameter.
    Reason: ...: name``)."""
    text = str(e).splitlines()[0]
    text = text.split("Reason: ", 1)[-1]
    return text.rsplit(": ", 1)[0][:300] if text.count(": ") else text[:300]


def float_param(description: str, lo: float, hi: float, read_only: bool = False) \
        -> ParameterDescriptor:
    """Descriptor of a double parameter with its range."""
    return ParameterDescriptor(type=ParameterType.PARAMETER_DOUBLE, description=description,
                               read_only=read_only,
                               floating_point_range=[FloatingPointRange(from_value=lo,
                                                                        to_value=hi)])


def int_param(description: str, lo: int, hi: int, read_only: bool = False) \
        -> ParameterDescriptor:
    """Descriptor of an integer parameter with its range."""
    return ParameterDescriptor(type=ParameterType.PARAMETER_INTEGER, description=description,
                               read_only=read_only,
                               integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)])


def string_param(description: str, read_only: bool = True) -> ParameterDescriptor:
    """Descriptor of a string parameter."""
    return ParameterDescriptor(type=ParameterType.PARAMETER_STRING, description=description,
                               read_only=read_only)


def string_array_param(description: str, read_only: bool = True) -> ParameterDescriptor:
    """Descriptor of a string array parameter."""
    return ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY,
                               description=description, read_only=read_only)


def load_node_config(node, sections: str) -> dict:
    """Declare the read-only ``config_file`` parameter and load that project YAML.

    ``sections`` names what the node reads from it (for the parameter's description).
    Raises :class:`ConfigError` when the parameter is unset or the file is refused.
    """
    node.declare_parameter("config_file", "", string_param(
        f"project YAML ({sections}); see config/"))
    path = node.get_parameter("config_file").value
    if not path:
        raise ConfigError(f"{node.get_name()}: parameter config_file: not set "
                          "(pass -p config_file:=FILE.yaml)")
    return load_config(path)


def load_link_config(node, kind: str):
    """:func:`load_node_config` and :class:`ConfigParameters` (as ``node.config``) for the link
    nodes (``kind``: link_emulator, coincidence or bell_test), with the window schedule of the
    result: ``(cfg, WindowSchedule)``; ConfigError when the schedule is inconsistent."""
    cfg = load_node_config(node, "bell, link_emulator, hardware, time")
    node.config = ConfigParameters(node, cfg, kind)
    cfg = node.config.cfg
    try:
        schedule = schedule_from_config(cfg)
    except ValueError as e:
        raise ConfigError(f"{cfg['_path']}: {e}") from None
    return cfg, schedule
