"""/diagnostics: status messages and the counters a node reports."""

from __future__ import annotations

import collections
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

#: DiagnosticStatus levels as integers (the message stores them as one byte).
OK, WARN, ERROR = 0, 1, 2


def diagnostic_status(node, name: str, level: int, message: str, values: dict) -> DiagnosticStatus:
    """A DiagnosticStatus named ``<node>: <name>`` (the node's name with its namespace, e.g.
    ``bs1/bell_test: links``) with ``values`` as key-value pairs."""
    return DiagnosticStatus(
        level=bytes([level]), name=f"{node.get_fully_qualified_name().lstrip('/')}: {name}",
        message=message,
        hardware_id=node.get_fully_qualified_name(),
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def publish_diagnostics(node, publisher, statuses, stamp) -> None:
    """Publish ``statuses`` as one DiagnosticArray stamped ``stamp``; with them, once a callback
    of the node failed, the ``callbacks`` status of its :class:`.run.CallbackGuard` (ERROR naming
    the exception of a bug)."""
    statuses = list(statuses)
    guard = getattr(node, "callback_guard", None)
    status = guard.status() if guard is not None else None
    if status is not None:
        statuses.append(diagnostic_status(node, "callbacks", *status))
    msg = DiagnosticArray(status=statuses)
    msg.header.stamp = stamp
    publisher.publish(msg)


#: Characters of an input a refusal may echo (the rest is cut, with "...").
ECHO_MAX = 200
#: Log lines one cause of refusal may take per period (the others are counted).
REFUSAL_LOG_LINES = 3
REFUSAL_LOG_PERIOD_S = 10.0


#: Wall seconds without an expected input (geometry, ephemerides) after which a node's
#: diagnostics say WARN, and ERROR: the input's publisher is probably gone.
STALE_WARN_S = 5.0
STALE_ERROR_S = 30.0


def staleness(what: str, age_s: float | None) -> tuple[int, str]:
    """``(level, message)`` of an input last heard ``age_s`` wall seconds ago (None: never):
    OK, WARN after :data:`STALE_WARN_S`, ERROR after :data:`STALE_ERROR_S`."""
    if age_s is None or age_s < STALE_WARN_S:
        return OK, ""
    level = ERROR if age_s >= STALE_ERROR_S else WARN
    return level, f"no {what} for {age_s:.0f} s (its publisher may be gone)"


def clip(text: str, limit: int = ECHO_MAX) -> str:
    """``text`` cut to ``limit`` characters, with "..." and the length where it was longer."""
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


class LogLimiter:
    """Log lines of a repeating cause, at most ``lines`` per ``period_s`` per cause; the next
    line after a quiet spell says how many were not logged (bounded: at most ``max_causes``
    causes are remembered)."""

    def __init__(self, lines: int = REFUSAL_LOG_LINES, period_s: float = REFUSAL_LOG_PERIOD_S,
                 clock=time.monotonic, max_causes: int = 1000):
        self.lines, self.period_s, self._time = lines, period_s, clock
        self.max_causes = max_causes
        self._seen = {}                       # cause -> (period start, lines, not logged)

    def __call__(self, cause, text: str) -> str | None:
        """``text`` to log now (with the count of those not logged since), or None when
        ``cause`` has had its lines this period.  The caller logs it at its own call site: rclpy
        refuses one call site that logs at two severities."""
        now = self._time()
        start, lines, quiet = self._seen.get(cause, (now, 0, 0))
        if now - start >= self.period_s:
            start, lines = now, 0
        out = None
        if lines < self.lines:
            out = text + (f" (and {quiet} more of this cause, not logged)" if quiet else "")
            lines, quiet = lines + 1, 0
        else:
            quiet += 1
        self._seen[cause] = (start, lines, quiet)
        if len(self._seen) > self.max_causes:      # forget the oldest half
            for k in list(self._seen)[: self.max_causes // 2]:
                del self._seen[k]
        return out


class Stats:
    """Counters a node reports on /diagnostics: totals, per-wall-second rates, refusals."""

    def __init__(self, logger, clock=time.monotonic):
        self._time = clock
        self.logger = logger
        self.counts = collections.Counter()
        self.refused = collections.Counter()
        self.last_refusal = ""
        self._prev = {}
        self._prev_t = self._time()
        self._limit = LogLimiter(clock=clock)

    def add(self, key: str, n: int = 1) -> None:
        self.counts[key] += n

    def refuse(self, what: str, reason: str) -> None:
        """Count and log one refused input; ``what`` is a short category (a counter name).

        The reason is cut to :data:`ECHO_MAX` characters.  A cause (``what`` and the reason up
        to its second ``:``, e.g. the link and the field) is logged at most
        :data:`REFUSAL_LOG_LINES` times per :data:`REFUSAL_LOG_PERIOD_S` (:class:`LogLimiter`)."""
        reason = clip(reason)
        self.refused[what] += 1
        self.last_refusal = f"{what}: {reason}"
        line = self._limit((what, ":".join(reason.split(":")[:2])), f"refused {what}: {reason}")
        if line is not None:
            self.logger.warning(line)

    def values(self) -> dict:
        now = self._time()
        dt = max(now - self._prev_t, 1e-9)
        out = {}
        for k, v in sorted(self.counts.items()):
            out[k] = v
            out[f"{k}_per_s"] = f"{(v - self._prev.get(k, 0)) / dt:.1f}"
        self._prev, self._prev_t = dict(self.counts), now
        out["refused_total"] = sum(self.refused.values())
        for k, v in sorted(self.refused.items()):
            out[f"refused_{k}"] = v
        out["last_refusal"] = self.last_refusal
        return out
