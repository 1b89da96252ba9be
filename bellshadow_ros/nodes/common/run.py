"""Start-up and spin of a node process: rclpy, signals, exit codes."""

from __future__ import annotations

import functools
import os
import signal
import sys
import time

import rclpy
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.signals import SignalHandlerOptions

from ...core.config import ConfigError
from ...core.procs import STOP_SIGNALS
from .diagnostics import LogLimiter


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


class CallbackGuard:
    """What the spin loop does with an exception out of a callback (one bad message, e.g. a
    /clock with negative seconds, raises in rclpy's own time source): count it and log it
    with its type, a kind at most a few times per period (:class:`.diagnostics.LogLimiter`);
    the node keeps spinning."""

    def __init__(self, logger, clock=time.monotonic):
        self.logger = logger
        self.count = 0
        self._limit = LogLimiter(clock=clock, max_causes=100)

    def failed(self, error: Exception) -> None:
        self.count += 1
        kind = f"{type(error).__name__}: {str(error)[:80]}"
        line = self._limit(kind, f"a callback failed and was skipped: {kind}")
        if line is not None:
            self.logger.error(line)


class _StopSignal:
    """SIGINT and SIGTERM. Before the spin (start-up) they raise KeyboardInterrupt at once; while
    the node spins the first one only sets :attr:`requested`, and the spin loop ends between two
    callbacks. Raised inside a callback, KeyboardInterrupt would cut it in the middle, and rclpy
    logs ``[FATAL] Exception in 'timers' callback`` with a traceback (the EventsExecutor of
    link_emulator, in the middle of a window). A second signal while a callback hangs raises."""

    def __init__(self):
        self.spinning = False
        self.requested = False

    def __call__(self, signum, frame):
        if self.spinning and not self.requested:
            self.requested = True
            return
        raise KeyboardInterrupt


def run(node_class, args=None, executor: str = "single") -> int:
    """Start rclpy, build the node, spin one executor until shutdown or the node is done.

    SIGINT and SIGTERM stop the spin between two callbacks (:class:`_StopSignal`) with the
    context still valid, so ``destroy_node`` can flush and log; a :class:`ConfigError` at
    start-up is printed and gives exit code 2. A node that sets ``self.done = True`` ends the
    spin with exit code ``self.exit_code``.
    ``executor``: ``"single"`` (SingleThreadedExecutor), ``"events"`` (rclpy's
    EventsExecutor, several times the message rate for nodes that take thousands of messages a
    second) or ``"multi"`` (a MultiThreadedExecutor of two threads, for a node whose long
    service calls run in their own callback group); the environment variable
    ``BELLSHADOW_EXECUTOR`` overrides it.
    """
    stop = _StopSignal()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    node = None
    code = 0
    try:
        # A node started with them held (core.procs.hold_stop_signals) and not through
        # bellshadow_ros.nodes: one held since the start is taken here, a stop before the spin.
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = node_class()
        kind = os.environ.get("BELLSHADOW_EXECUTOR", executor)
        if kind == "events":
            from rclpy.experimental import EventsExecutor
            spinner = EventsExecutor()
        elif kind == "multi":
            spinner = MultiThreadedExecutor(num_threads=2)
        else:
            spinner = SingleThreadedExecutor()
        spinner.add_node(node)
        guard = CallbackGuard(node.get_logger())
        stop.spinning = True
        while rclpy.ok() and not stop.requested and not getattr(node, "done", False):
            try:
                spinner.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as e:            # a callback failed: this node keeps running
                guard.failed(e)
        code = 0 if stop.requested else getattr(node, "exit_code", 0)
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
