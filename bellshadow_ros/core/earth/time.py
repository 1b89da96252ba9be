"""Sim time: integer nanoseconds since the Unix epoch (UTC), and Skyfield times of it.

The graph's sim time travels in ROS ``builtin_interfaces/Time`` (``int32`` seconds since the
Unix epoch), so it must lie in :data:`ROS_TIME_MIN_UTC` .. :data:`ROS_TIME_MAX_UTC`
(:func:`check_ros_time`).
"""

from __future__ import annotations

import functools
from datetime import datetime, timedelta, timezone

import numpy as np
from skyfield.api import load

from ..units import NS_PER_S

#: Last second of ROS time: ``builtin_interfaces/Time.sec`` is an int32 (it wraps after it).
ROS_TIME_MAX_UNIX_S = 2**31 - 1
ROS_TIME_MIN_UTC = "1970-01-01T00:00:00Z"
ROS_TIME_MAX_UTC = "2038-01-19T03:14:07Z"
_UNIX_EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)


class TimeError(ValueError):
    """A time that cannot be used: ``where`` it came from and ``reason``, the message both."""

    def __init__(self, where: str, reason: str):
        super().__init__(f"{where}: {reason}")
        self.where = where
        self.reason = reason


@functools.lru_cache(maxsize=1)
def timescale():
    """Skyfield's timescale with its built-in leap-second table (no download)."""
    return load.timescale(builtin=True)


def parse_utc(text: str, where: str = "time") -> datetime:
    """Parse an ISO 8601 UTC instant such as ``2026-06-21T03:00:00Z``."""
    try:
        dt = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
        if dt.tzinfo is None:
            dt = dt.replace(tzinfo=timezone.utc)
        return dt.astimezone(timezone.utc)
    except (ValueError, OverflowError):  # OverflowError: year 1 or 9999 with an offset
        shown = repr(text) if len(repr(text)) <= 60 else repr(text)[:57] + "..."
        raise TimeError(where, f"not an ISO 8601 UTC time: {shown}") from None


def utc_to_unix_ns(text: str, where: str = "time") -> int:
    """Integer nanoseconds since the Unix epoch of an ISO 8601 UTC instant, whole seconds."""
    return int(round(parse_utc(text, where).timestamp())) * NS_PER_S


def unix_ns_to_utc(unix_ns: int) -> str:
    """ISO 8601 UTC of ``unix_ns`` (ns since the Unix epoch), to the millisecond."""
    ns = int(unix_ns)
    dt = _UNIX_EPOCH + timedelta(seconds=ns // NS_PER_S, microseconds=(ns % NS_PER_S) // 1000)
    return dt.strftime("%Y-%m-%dT%H:%M:%S.") + f"{(ns % NS_PER_S) // 1_000_000:03d}Z"


def check_ros_time(unix_ns: int, where: str = "time") -> int:
    """``unix_ns`` if ROS time can carry it (:data:`ROS_TIME_MIN_UTC` ..
    :data:`ROS_TIME_MAX_UTC`), else TimeError naming ``where``."""
    if 0 <= unix_ns <= ROS_TIME_MAX_UNIX_S * NS_PER_S:
        return unix_ns
    try:
        at = (_UNIX_EPOCH + timedelta(seconds=unix_ns // NS_PER_S)).strftime("%Y-%m-%dT%H:%M:%SZ")
    except OverflowError:
        at = f"{unix_ns // NS_PER_S} s after the Unix epoch"
    if unix_ns < 0:
        raise TimeError(where, f"{at} is before {ROS_TIME_MIN_UTC}: ROS time (int32 seconds "
                        "since the Unix epoch) cannot carry it")
    raise TimeError(where, f"{at} is after {ROS_TIME_MAX_UTC}: ROS time (int32 seconds since "
                    "the Unix epoch) wraps there")


def skyfield_time(unix_ns):
    """Skyfield Time of integer nanoseconds since the Unix epoch (scalar or array)."""
    ns = np.asarray(unix_ns, dtype=np.int64)
    return timescale().utc(1970, 1, 1, 0, 0, ns // NS_PER_S + (ns % NS_PER_S) * 1e-9)
