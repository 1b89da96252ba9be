"""Sim time: integer nanoseconds since the Unix epoch (UTC), and Skyfield times of it."""

from __future__ import annotations

import functools
from datetime import datetime, timezone

import numpy as np
from skyfield.api import load

from ..units import NS_PER_S


class TimeError(ValueError):
    """A time that cannot be used; the message names where it came from."""


@functools.lru_cache(maxsize=1)
def timescale():
    """Skyfield's timescale with its built-in leap-second table (no download)."""
    return load.timescale(builtin=True)


def parse_utc(text: str, where: str = "time") -> datetime:
    """Parse an ISO 8601 UTC instant such as ``2026-06-21T03:00:00Z``."""
    try:
        dt = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError:
        raise TimeError(f"{where}: not an ISO 8601 UTC time: {text!r}") from None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    return dt.astimezone(timezone.utc)


def utc_to_unix_ns(text: str, where: str = "time") -> int:
    """Integer nanoseconds since the Unix epoch of an ISO 8601 UTC instant, whole seconds."""
    return int(round(parse_utc(text, where).timestamp())) * NS_PER_S


def skyfield_time(unix_ns):
    """Skyfield Time of integer nanoseconds since the Unix epoch (scalar or array)."""
    ns = np.asarray(unix_ns, dtype=np.int64)
    return timescale().utc(1970, 1, 1, 0, 0, ns // NS_PER_S + (ns % NS_PER_S) * 1e-9)
