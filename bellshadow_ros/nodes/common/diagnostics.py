"""/diagnostics: status messages and the counters a node reports."""

from __future__ import annotations

import collections
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

#: DiagnosticStatus levels as integers (the message stores them as one byte).
OK, WARN, ERROR = 0, 1, 2


def diagnostic_status(node, name: str, level: int, message: str, values: dict) -> DiagnosticStatus:
    """A DiagnosticStatus named ``<node>: <name>`` with ``values`` as key-value pairs."""
    return DiagnosticStatus(
        level=bytes([level]), name=f"{node.get_name()}: {name}", message=message,
        hardware_id=node.get_fully_qualified_name(),
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def publish_diagnostics(node, publisher, statuses, stamp) -> None:
    """Publish ``statuses`` as one DiagnosticArray stamped ``stamp``."""
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = stamp
    publisher.publish(msg)


class Stats:
    """Counters a node reports on /diagnostics: totals, per-wall-second rates, refusals."""

    def __init__(self, logger):
        self._time = time.monotonic
        self.logger = logger
        self.counts = collections.Counter()
        self.refused = collections.Counter()
        self.last_refusal = ""
        self._prev = {}
        self._prev_t = self._time()

    def add(self, key: str, n: int = 1) -> None:
        self.counts[key] += n

    def refuse(self, what: str, reason: str) -> None:
        """Count and log one refused input; ``what`` is a short category (a counter name)."""
        self.refused[what] += 1
        self.last_refusal = f"{what}: {reason}"
        self.logger.warning(f"refused {what}: {reason}")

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
