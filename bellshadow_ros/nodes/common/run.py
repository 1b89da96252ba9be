"""Start-up and spin of a node process: rclpy, signals, exit codes."""

from __future__ import annotations

import collections
import functools
import os
import signal
import sys
import threading
import time
import traceback

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from ...core.config import ConfigError
from ...core.earth.orbits import OrbitError
from ...core.earth.stations import StationError
from ...core.earth.time import TimeError
from ...core.graph.finish import DRAIN_S, RunFinish
from ...core.procs import STOP_SIGNALS
from .diagnostics import ERROR, OK, LogLimiter
from .names import RUN_END_MARK, TOPIC_RUN_END
from .qos import LATCHED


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


#: A bug (an exception that is no refusal) repeated this many times within
#: :data:`BUG_PERIOD_S` wall seconds ends the node (exit code :data:`BUG_EXIT_CODE`), so that
#: the launcher's restart policy acts.
BUG_REPEATS = 20
BUG_PERIOD_S = 10.0
#: Exit code of a node ended by a repeating bug (on-failure restarts it).
BUG_EXIT_CODE = 1
#: Wall seconds a node's teardown (``destroy_node``, ``rclpy.shutdown``) may take beyond its own
#: stop work (the node's ``stop_work_s``, default :data:`STOP_WORK_S`) before the process ends
#: anyway (:class:`TeardownWatchdog`): DDS teardown under rclpy can hang on a futex
#: (ros2/rclpy#456), and a link emulator that had logged its stop line hung so for minutes,
#: until the launcher killed it.
TEARDOWN_S = 10.0
STOP_WORK_S = 5.0
#: The project's own refusals of bad input: raised out of a callback they are counted, not bugs.
REFUSALS = (ConfigError, StationError, OrbitError, TimeError)


def is_hostile_clock(error: BaseException) -> bool:
    """True for an exception raised in rclpy's own time source (a /clock message it cannot
    take, e.g. negative seconds): hostile input, not a bug of the node."""
    tb = error.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.replace("\\", "/").endswith("rclpy/time_source.py"):
            return True
        tb = tb.tb_next
    return False


class CallbackGuard:
    """What the spin loop does with an exception out of a callback.

    A refusal (:data:`REFUSALS`, or a /clock rclpy's time source cannot take:
    :func:`is_hostile_clock`) is counted and logged with its type, a kind at most a few times per
    period (:class:`.diagnostics.LogLimiter`); the node keeps spinning. Any other exception is a
    bug: counted per kind (its type and where it was raised), the node's /diagnostics turn ERROR
    naming it (:meth:`status`), and :meth:`failed` returns True once one kind has repeated
    :data:`BUG_REPEATS` times within :data:`BUG_PERIOD_S`: the caller ends the node."""

    def __init__(self, logger, clock=time.monotonic, repeats: int = BUG_REPEATS,
                 period_s: float = BUG_PERIOD_S):
        self.logger = logger
        self.count = 0                                  # every exception taken
        self.refused = collections.Counter()            # refusal kind -> count
        self.bugs = collections.Counter()               # bug kind -> count
        self.last_bug = ""
        self.repeats, self.period_s, self._time = repeats, period_s, clock
        self._recent = {}                               # bug kind -> deque of wall times
        self._limit = LogLimiter(clock=clock, max_causes=100)

    @staticmethod
    def kind(error: BaseException) -> str:
        """``ValueError at window.py:123``: the type and the innermost frame it was raised in."""
        tb, where = error.__traceback__, ""
        while tb is not None:
            where = f" at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}"
            tb = tb.tb_next
        return f"{type(error).__name__}{where}"

    def failed(self, error: Exception) -> bool:
        """Take one exception out of a callback; True: a bug has repeated enough to end the
        node (its traceback is logged, once)."""
        self.count += 1
        text = f"{type(error).__name__}: {str(error)[:80]}"
        if isinstance(error, REFUSALS) or is_hostile_clock(error):
            self.refused[type(error).__name__] += 1
            line = self._limit(text, f"a callback failed and was skipped: {text}")
            if line is not None:
                self.logger.error(line)
            return False
        kind = self.kind(error)
        self.bugs[kind] += 1
        self.last_bug = f"{kind}: {str(error)[:200]}"
        now = self._time()
        recent = self._recent.setdefault(kind, collections.deque())
        recent.append(now)
        while recent and now - recent[0] > self.period_s:
            recent.popleft()
        if len(recent) >= self.repeats:
            trace = "".join(traceback.format_exception(type(error), error, error.__traceback__))
            self.logger.fatal(f"a callback bug repeated {len(recent)} times in "
                              f"{self.period_s:g} s, ending the node (exit code "
                              f"{BUG_EXIT_CODE}): {self.last_bug}\n{trace}")
            return True
        line = self._limit(kind, f"a callback failed (a bug): {self.last_bug}")
        if line is not None:
            self.logger.error(line)
        return False

    def status(self) -> tuple[int, str, dict] | None:
        """``(level, message, values)`` for /diagnostics: ERROR naming the last bug once a bug
        happened, OK with the counts when only refusals were skipped, None when nothing was."""
        if not self.count:
            return None
        values = {"skipped_total": self.count,
                  **{f"refused {k}": v for k, v in sorted(self.refused.items())},
                  **{f"bug {k}": v for k, v in sorted(self.bugs.items())}}
        if self.bugs:
            return ERROR, f"callback bug: {self.last_bug}", values
        return OK, "", values


#: The parameter every node with sim time has: see :class:`RunEnd`.
CLOCK_SILENCE_PARAM = "clock_silence_s"
#: Wall seconds a node spins on once the clock owner announced the end (the last windows'
#: messages still in flight are taken).
RUN_END_GRACE_S = 1.0


class RunEnd:
    """The end of the run, for a node whose clock owner runs elsewhere (``bellshadow launch``
    on a host without the ephemeris sets ``clock_silence_s``): the clock owner's announcement
    on ``run_end`` (transient local: a node started after it still hears it while the clock
    owner lives), or its /clock silent ``silence_s`` wall seconds after sim time had advanced
    (the clock owner was stopped or lost; ``silence_s`` 0: never). :meth:`poll` gives why
    the run ended, or None; :attr:`end_ns` the sim time announced (None before)."""

    def __init__(self, node, silence_s: float, clock=time.monotonic):
        self.node, self.silence_s, self._wall = node, float(silence_s), clock
        self._announced = None         # (wall s it came, sim ns it names)
        self._sim_ns = 0
        self._first_ns = None
        self._advanced = False
        self._changed_at = clock()
        node.create_subscription(Clock, TOPIC_RUN_END, self._on_end, LATCHED)

    def _on_end(self, msg) -> None:
        if self._announced is None:
            self._announced = (self._wall(), msg.clock.sec * 10**9 + msg.clock.nanosec)

    @property
    def end_ns(self) -> int | None:
        return None if self._announced is None else self._announced[1]

    def poll(self) -> str | None:
        now = self._wall()
        if self._announced is not None:
            came, end_ns = self._announced
            if now - came >= RUN_END_GRACE_S:
                return f"at sim {_utc(end_ns)} (the clock owner announced its end)"
            return None
        sim_ns = self.node.get_clock().now().nanoseconds
        if sim_ns != self._sim_ns:
            self._sim_ns, self._changed_at = sim_ns, now
            if self._first_ns is None:
                self._first_ns = sim_ns
            elif sim_ns != self._first_ns:
                self._advanced = True       # held at start_utc by the start gate: not yet
        elif self._advanced and self.silence_s > 0 and now - self._changed_at >= self.silence_s:
            return (f"after sim {_utc(sim_ns)}: /clock silent for {self.silence_s:g} s (the "
                    "clock owner stopped or is unreachable)")
        return None


def _utc(unix_ns: int) -> str:
    """``2026-06-21T00:07:00.200Z``."""
    return (time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(unix_ns // 10**9))
            + f".{unix_ns % 10**9 // 10**6:03d}Z")


def run_end_of(node) -> RunEnd | None:
    """The :class:`RunEnd` of a node with sim time whose ``clock_silence_s`` parameter is
    above 0 (declared here, default 0: the node runs until stopped), or of a producer (a node
    with ``finish_run``: it finishes its windows at the announced end), else None."""
    if not node.get_parameter("use_sim_time").value:
        return None
    silence_s = node.declare_parameter(
        CLOCK_SILENCE_PARAM, 0.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE, read_only=True,
            description="the clock owner runs elsewhere: end when it announces the end of the "
                        "run, or when /clock has been silent this long after it had run "
                        "[wall s]; 0: run until stopped")).value
    return RunEnd(node, silence_s) if silence_s > 0 or hasattr(node, "finish_run") else None


def _finish(node, run_end: RunEnd, finish: RunFinish | None):
    """A producer's finish at the run's end: ``(finish, why the node stops or None)``. The
    node is told the end once (``node.finish_run(end_ns)``) and sets ``done`` when every
    window due up to it is out; the bound cut logs how many were left
    (``node.finish_left()``: ``(what, how many)``)."""
    if finish is None:
        finish = RunFinish(run_end.end_ns)
        node.get_logger().info(f"the run ends at sim {_utc(finish.end_ns)}: finishing the "
                               "windows due up to it")
        node.finish_run(finish.end_ns)
    why = f"at sim {_utc(finish.end_ns)} (the clock owner announced its end)"
    if getattr(node, "done", False):
        return finish, why
    if finish.over():
        node.get_logger().warning(finish.left_line(*node.finish_left()))
        return finish, why
    return finish, None


def _drain(node, spinner) -> None:
    """A consumer at its stop spins on until ``node.drained()`` (what its producers' final
    tallies name has been taken), at most DRAIN_S wall seconds; a warning names what was
    left (``node.drain_left()``: ``(what, how many)``)."""
    t0 = time.monotonic()
    while rclpy.ok() and not node.drained():
        if time.monotonic() - t0 >= DRAIN_S:
            what, left = node.drain_left()
            node.get_logger().warning(f"stopping with {left} {what} its producers sent not "
                                      f"taken within {DRAIN_S:g} s")
            return
        spinner.spin_once(timeout_sec=0.05)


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


class TeardownWatchdog:
    """Ends the process with ``code`` if its teardown has not finished within ``bound_s``
    wall seconds: a thread that logs why and calls ``os._exit`` (when the GIL is free), and
    SIGALRM a few seconds later for a teardown stuck in C with the GIL held (the kernel ends
    the process: the launcher sees signal 14). :meth:`cancel` when the teardown is done."""

    def __init__(self, bound_s: float, code: int, name: str):
        self._done = threading.Event()
        self.bound_s, self.code, self.name = bound_s, code, name
        self._thread = threading.Thread(target=self._watch, name="teardown-watchdog",
                                        daemon=True)
        self._thread.start()
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(int(bound_s) + 5)

    def _watch(self) -> None:
        if self._done.wait(self.bound_s):
            return
        print(f"[{self.name}] teardown still running after {self.bound_s:g} s (DDS teardown "
              f"hung): the process ends with exit code {self.code}", file=sys.stderr,
              flush=True)
        sys.stdout.flush()
        os._exit(self.code)

    def cancel(self) -> None:
        """The teardown is done; the interpreter's own exit (atexit handlers, a sink's last
        flush) gets as long again, bounded by SIGALRM."""
        self._done.set()
        signal.alarm(int(self.bound_s) + 5)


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
    ``BELLSHADOW_EXECUTOR`` overrides it. A node whose clock owner runs elsewhere ends with
    the run (:class:`RunEnd`, exit code 0).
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
        guard = node.callback_guard = CallbackGuard(node.get_logger())
        run_end, why, bug, finish = run_end_of(node), None, False, None
        finisher = hasattr(node, "finish_run")
        stop.spinning = True
        while rclpy.ok() and not stop.requested:
            if finisher and (finish is not None or run_end.end_ns is not None):
                finish, why = _finish(node, run_end, finish)
            elif getattr(node, "done", False):
                break
            else:
                why = run_end.poll() if run_end is not None else None
            if why is not None:
                node.get_logger().info(f"{RUN_END_MARK} {why}: stopping")
                break
            try:
                spinner.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as e:            # a callback failed: a bug that repeats ends it
                if guard.failed(e):
                    bug = True
                    break
        code = BUG_EXIT_CODE if bug else 0 if stop.requested or why is not None \
            else getattr(node, "exit_code", 0)
        if not bug and hasattr(node, "drained"):
            _drain(node, spinner)
    except ConfigError as e:
        print(f"[{node_class.__name__}] configuration refused: {e}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the cleanup
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        watchdog = TeardownWatchdog(
            getattr(node, "stop_work_s", STOP_WORK_S) + TEARDOWN_S, code,
            node.get_name() if node is not None else node_class.__name__)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        watchdog.cancel()
    return code
