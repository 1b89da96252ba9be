"""What every bellshadow node shares: QoS profiles, topic names, diagnostics, start-up."""

from __future__ import annotations

import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.config import ConfigError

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


def run(node_class, args=None) -> int:
    """Start rclpy, build the node, spin until shutdown or the node says it is done.

    A :class:`ConfigError` at start-up is printed and gives exit code 2; Ctrl-C stops cleanly.
    A node that sets ``self.done = True`` ends the spin with exit code ``self.exit_code``.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_class()
        while rclpy.ok() and not getattr(node, "done", False):
            rclpy.spin_once(node, timeout_sec=0.1)
        code = getattr(node, "exit_code", 0)
    except ConfigError as e:
        print(f"[{node_class.__name__}] configuration refused: {e}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
