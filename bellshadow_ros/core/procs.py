"""Process helpers shared by the core's worker pool, the launcher and the viewer sinks."""

from __future__ import annotations

import ctypes
import signal
import sys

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
