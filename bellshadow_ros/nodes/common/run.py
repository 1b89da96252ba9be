"""Start-up and spin of a node process: rclpy, signals, exit codes."""

from __future__ import annotations

import functools
import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from ...core.config import ConfigError


def shutdown_safe(fn):
    """Wrap a callback: an exception raised because the context is shutting down (Ctrl-C while
    it publishes) is dropped; any other is raised as usual."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as e:
            if not rclpy.ok() or "context is invalid" in str(e):
                return None
            raise
    return wrapper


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
