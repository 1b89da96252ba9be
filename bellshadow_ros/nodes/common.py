"""What every bellshadow node shares: QoS profiles, topic names, diagnostics, start-up."""

from __future__ import annotations

import os
import signal
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.config import ConfigError, load_config

#: Data that must not be lost (ephemerides, clicks, counts, tests, shadows): reliable, volatile.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: State a late joiner needs at once (station registry, configuration): transient local.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock: only the newest value matters.
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)

TOPIC_EPHEMERIS = "/constellation/ephemeris"
TOPIC_LINK_GEOMETRY = "/links/geometry"
TOPIC_GROUND_STATIONS = "/ground_stations"
SERVICE_REGISTER = "/ground_stations/register"


def float_param(description: str, lo: float, hi: float, read_only: bool = False) \
        -> ParameterDescriptor:
    """Descriptor of a double parameter with its range."""
    return ParameterDescriptor(type=ParameterType.PARAMETER_DOUBLE, description=description,
                               read_only=read_only,
                               floating_point_range=[FloatingPointRange(from_value=lo,
                                                                        to_value=hi)])


def string_param(description: str, read_only: bool = True) -> ParameterDescriptor:
    """Descriptor of a string parameter."""
    return ParameterDescriptor(type=ParameterType.PARAMETER_STRING, description=description,
                               read_only=read_only)


def load_node_config(node, sections: str) -> dict:
    """Declare the read-only ``config_file`` parameter and load that project YAML.

    ``sections`` names what the node reads from it (for the parameter's description).
    Raises :class:`ConfigError` when the parameter is unset or the file is refused.
    """
    node.declare_parameter("config_file", "", string_param(
        f"project YAML ({sections}); see config/"))
    path = node.get_parameter("config_file").value
    if not path:
        raise ConfigError("parameter config_file: not set (pass -p config_file:=FILE.yaml)")
    return load_config(path)


def diagnostic_status(node, name: str, level: int, message: str, values: dict) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=bytes([level]), name=f"{node.get_name()}: {name}", message=message,
        hardware_id=node.get_fully_qualified_name(),
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def publish_diagnostics(node, publisher, statuses, stamp) -> None:
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = stamp
    publisher.publish(msg)


#: DiagnosticStatus levels as integers (the message stores them as one byte).
OK, WARN, ERROR = 0, 1, 2


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def run(node_class, args=None, executor: str = "single") -> int:
    """Start rclpy, build the node, spin one executor until shutdown or the node is done.

    SIGINT and SIGTERM stop the spin with the context still valid, so ``destroy_node`` can
    flush and log; a :class:`ConfigError` at start-up is printed and gives exit code 2. A node
    that sets ``self.done = True`` ends the spin with exit code ``self.exit_code``.
    ``executor``: ``"single"`` (SingleThreadedExecutor) or ``"events"`` (rclpy's
    EventsExecutor, several times the message rate for nodes that take thousands of messages a
    second); the environment variable ``BELLSHADOW_EXECUTOR`` overrides it.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _raise_interrupt)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    node = None
    code = 0
    try:
        node = node_class()
        kind = os.environ.get("BELLSHADOW_EXECUTOR", executor)
        if kind == "events":
            from rclpy.experimental import EventsExecutor
            spinner = EventsExecutor()
        else:
            spinner = SingleThreadedExecutor()
        spinner.add_node(node)
        while rclpy.ok() and not getattr(node, "done", False):
            spinner.spin_once(timeout_sec=0.1)
        code = getattr(node, "exit_code", 0)
    except ConfigError as e:
        print(f"[{node_class.__name__}] configuration refused: {e}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the cleanup
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
