"""Parameter descriptors and the project config a node loads at start-up."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from ...core.config import ConfigError, load_config
from ...core.graph.schedule import schedule_from_config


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


def comma_list(value: str, fallback: list) -> list:
    """A comma-separated parameter as a list; ``fallback`` when it is empty."""
    return [x.strip() for x in value.split(",") if x.strip()] if value else list(fallback)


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


def load_link_config(node):
    """:func:`load_node_config` for the link nodes, with the window schedule of that config:
    ``(cfg, WindowSchedule)``; ConfigError when the schedule is inconsistent."""
    cfg = load_node_config(node, "bell, link_emulator, hardware, time")
    try:
        schedule = schedule_from_config(cfg)
    except ValueError as e:
        raise ConfigError(f"{cfg['_path']}: {e}") from None
    return cfg, schedule
