"""Acquisition windows on sim time and their generators (docs/physics.md §7).

* :func:`window_rng` derives each window's generator from ``(seed, stable_hash(link_id),
  window_index, stream)`` -- never from a shared stream, so the result of window k does not
  depend on which windows were emulated before it, by which process, or after a restart.
* :class:`WindowSchedule`: window k covers sim time ``[epoch + k t_acq, epoch + (k+1) t_acq)``
  (integer nanoseconds since the Unix epoch).  With ``test_period_s > 0`` only the first
  ``n_runs`` windows of every test period are emulated (one Bell test per period); with 0 every
  window is (continuous acquisition).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.crossref import acquisition_ns, period_windows
from ..earth.time import utc_to_unix_ns
from ..shard import stable_hash  # noqa: F401 - part of this module's API
from ..units import NS_PER_S

#: RNG streams of one window: emission (emulator), coincidence search (multi-click outcomes).
STREAM_EMIT = 0
STREAM_COINCIDE = 1


def window_rng(seed: int, link_id: str, window_index: int, stream: int = STREAM_EMIT,
               link_hash: int | None = None):
    """The generator of one window of one link:
    ``default_rng([seed, hash(link_id), k, stream])``; ``link_hash``: ``stable_hash(link_id)``
    when the caller has it (many windows of one link)."""
    if window_index < 0:
        raise ValueError(f"window_index must be >= 0, got {window_index}")
    h = stable_hash(link_id) if link_hash is None else int(link_hash)
    return np.random.default_rng([int(seed), h, int(window_index), int(stream)])


# ----------------------------------------------------------------------------- schedule
@dataclass(frozen=True)
class WindowSchedule:
    """Acquisition windows on sim time, integer nanoseconds since the Unix epoch.

    ``period_windows`` is the number of windows per test period (0: continuous); the first
    ``n_runs`` windows of each period are active.
    """

    epoch_ns: int
    t_acq_ns: int
    n_runs: int
    period_windows: int = 0

    @classmethod
    def from_config(cls, cfg: dict, epoch_ns: int) -> "WindowSchedule":
        """The schedule of a loaded config from ``epoch_ns``: windows of ``bell.t_acq_s`` in
        whole ns (:func:`..config.crossref.acquisition_ns`), test periods by
        :func:`..config.crossref.period_windows` (ValueError naming the key)."""
        return cls(int(epoch_ns), acquisition_ns(cfg), int(cfg["bell"]["n_runs"]),
                   period_windows(cfg))

    @property
    def t_acq_s(self) -> float:
        """The window length, s: the one ``t_acq_s`` of the live graph (a window's physics,
        :class:`..graph.window.PhysicsParams`, reads it from here)."""
        return self.t_acq_ns / NS_PER_S

    def start_ns(self, k: int) -> int:
        return self.epoch_ns + int(k) * self.t_acq_ns

    def end_ns(self, k: int) -> int:
        return self.epoch_ns + (int(k) + 1) * self.t_acq_ns

    def index_of(self, t_ns: int) -> int:
        """Index of the window that holds ``t_ns`` (may be negative before the epoch)."""
        return (int(t_ns) - self.epoch_ns) // self.t_acq_ns

    def is_active(self, k: int) -> bool:
        return k >= 0 and (self.period_windows == 0 or k % self.period_windows < self.n_runs)

    def test_index(self, k: int) -> int:
        """The Bell test a window belongs to (continuous: consecutive blocks of n_runs)."""
        return k // (self.period_windows or self.n_runs)

    def active_before(self, k: int) -> int:
        """Number of active windows with index in ``[0, k)``."""
        k = max(int(k), 0)
        if self.period_windows == 0:
            return k
        full, part = divmod(k, self.period_windows)
        return full * self.n_runs + min(part, self.n_runs)

    def active_between(self, a: int, b: int) -> int:
        """Number of active windows strictly between window indices ``a`` and ``b``."""
        return max(0, self.active_before(b) - self.active_before(int(a) + 1))

    def next_active(self, k: int) -> int:
        """The first active window index > ``k``."""
        k = max(int(k) + 1, 0)
        if self.period_windows == 0 or k % self.period_windows < self.n_runs:
            return k
        return (k // self.period_windows + 1) * self.period_windows

    def due(self, after_k: int, until_ns: int, limit: int | None = None) -> list:
        """Active windows after ``after_k`` that have ended by ``until_ns`` (at most ``limit``)."""
        out = []
        k = self.next_active(after_k)
        while self.end_ns(k) <= until_ns and (limit is None or len(out) < limit):
            out.append(k)
            k = self.next_active(k)
        return out



def epoch_ns_from_config(cfg: dict) -> int:
    """The schedule's epoch: ``time.start_utc`` as integer ns (as the ephemeris model does)."""
    return utc_to_unix_ns(cfg["time"]["start_utc"], "time.start_utc")


def schedule_from_config(cfg: dict) -> WindowSchedule:
    """:class:`WindowSchedule` of a loaded config (ValueError naming the key if inconsistent)."""
    return WindowSchedule.from_config(cfg, epoch_ns_from_config(cfg))

