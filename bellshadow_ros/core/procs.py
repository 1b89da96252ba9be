"""Process helpers shared by the core's worker pool, the launcher and the viewer sinks."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies, even by SIGKILL
    (Linux ``prctl(PR_SET_PDEATHSIG)``); False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        return ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, int(sig)) == 0
    except (OSError, AttributeError):
        return False


#: The signals that stop a node of the graph.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def hold_stop_signals() -> None:
    """Block :data:`STOP_SIGNALS` (in a child before exec: the mask survives exec, and Python
    leaves it alone). One that comes is held pending until :func:`quiet_start` or the
    process's own handlers take it, instead of raising KeyboardInterrupt in the middle of an
    import, where nothing can catch it."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)


def _end_quietly(signum, frame) -> None:
    sys.stderr.write(f"stopped by {signal.Signals(signum).name} while starting\n")
    sys.stderr.flush()
    os._exit(0)


def quiet_start() -> bool:
    """In a process started with :data:`STOP_SIGNALS` held (:func:`hold_stop_signals`, as
    ``bellshadow launch`` starts its nodes): from now until the process sets handlers of its
    own, a stop signal (or one held since the start) ends it at once with exit code 0 and one
    line, no traceback; then the signals are let through. Nothing is done (False) in a
    process that does not hold them, or outside the main thread."""
    if threading.current_thread() is not threading.main_thread() \
            or not set(STOP_SIGNALS) <= signal.pthread_sigmask(signal.SIG_BLOCK, []):
        return False
    for sig in STOP_SIGNALS:
        signal.signal(sig, _end_quietly)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    return True


def session_domain_id(environ=None) -> str:
    """The ROS domain of a test session or benchmark: the exported ``ROS_DOMAIN_ID`` when it
    is one of ROS's 0-101, else a random one of 1-101 (so parallel runs on one machine rarely
    meet; 0 is left to interactive use)."""
    import os
    import random
    value = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "")
    if value.strip().isdigit() and 0 <= int(value) <= 101:
        return str(int(value))
    return str(random.SystemRandom().randint(1, 101))


def stop_processes(procs: dict, timeout_s: float = 5.0,
                   finish_s: dict[str, float] | None = None) -> None:
    """SIGINT every live process, then SIGTERM, then SIGKILL, each stage bounded in time: the
    SIGINT stage ``timeout_s``, or ``finish_s[name]`` for a process that finishes files at its
    stop (the recorder: the bag, the summary, the .rrd and its compaction)."""
    finish_s = finish_s or {}
    for stage, (sig, wait_s) in enumerate(((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0),
                                           (signal.SIGKILL, 2.0))):
        live = {k: p for k, p in procs.items() if p.poll() is None}
        if not live:
            return
        for p in live.values():
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        t0 = time.monotonic()
        for name, p in live.items():
            limit = max(wait_s, finish_s.get(name, 0.0)) if stage == 0 else wait_s
            try:
                p.wait(timeout=max(0.0, t0 + limit - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
