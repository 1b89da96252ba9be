"""Bell tests assembled from a link's stream of per-window tables (docs/physics.md §4).

A test is ``n_runs`` consecutive windows of one link: consecutive sequence numbers and window
indices, and the same analyser settings.  A sequence gap is counted as lost windows and a test
never spans it; a window index that jumps (the next test block) or a change of settings starts
a new test; a smaller sequence number on a later window means its publisher restarted, and the
current test restarts (with a schedule, the active windows between the last window before
the restart and the first after it are counted as lost: the outage is visible).  A sequence
number may not run ahead of the window index (more windows lost than windows passed:
refused).  The first window a link's assembly sees with sequence number s > 0 had s windows
before it that this assembly never saw (its node restarted, or started late): they are
counted as lost too (``Added.before_start``).  A test is ready every ``stride_runs`` runs once
``n_runs`` are held.
"""

from __future__ import annotations

import collections
from typing import NamedTuple


class Added(NamedTuple):
    """What one window did to a link's tests."""
    refused: str = ""          # why the window was not used ("" when it was)
    restarted: bool = False    # its publisher restarted (sequence went back)
    lost: int = 0              # windows lost before it (sequence gap)
    ready: tuple | None = None  # the runs of a test that is now complete, oldest first
    before_start: int = 0      # of ``lost``: windows published before the first one seen


class LinkTestAssembly:
    """The rolling test of one link: feed windows in arrival order with :meth:`add`."""

    def __init__(self, n_runs: int, stride_runs: int | None = None, schedule=None):
        self.n_runs = int(n_runs)
        self.stride_runs = int(stride_runs or n_runs)
        self.runs = collections.deque(maxlen=self.n_runs)
        self.last_seq = None
        self.last_index = None
        self.windows_lost = 0
        self.since_ready = 0
        self.settings_key = None
        self.schedule = schedule     # WindowSchedule: counts the windows a publisher's outage lost

    def _restart(self) -> None:
        self.runs.clear()
        self.since_ready = 0

    def add(self, window_index: int, sequence: int, settings_key, run) -> Added:
        """Take window ``window_index`` (sequence number ``sequence``, settings ``settings_key``,
        payload ``run``: whatever the caller tests later, e.g. its table)."""
        if self.last_index is not None and window_index <= self.last_index:
            return Added(refused=f"window from the past: window {window_index} (sequence "
                                 f"{sequence}) after window {self.last_index}")
        if self.last_seq is not None and sequence - self.last_seq > window_index - self.last_index:
            return Added(refused=f"sequence {sequence} jumps further than window {window_index}"
                                 f" (after sequence {self.last_seq}, window {self.last_index}):"
                                 " more windows lost than windows passed")
        restarted = self.last_seq is not None and sequence <= self.last_seq
        lost = 0
        if self.last_index is None:               # the first window this assembly sees
            if sequence > window_index:
                return Added(refused=f"sequence {sequence} is larger than its window index "
                                     f"{window_index}: more windows than the schedule has")
            lost = before = int(sequence)
            self.windows_lost += lost
        else:
            before = 0
        if restarted:
            # the publisher restarted: the active windows it did not publish are lost
            if self.schedule is not None:
                lost = self.schedule.active_between(self.last_index, window_index)
                self.windows_lost += lost
            self.last_seq = None
            self._restart()
        if self.last_seq is not None and sequence > self.last_seq + 1:
            lost = int(sequence - self.last_seq - 1)
            self.windows_lost += lost
            self._restart()
        elif self.last_index is not None and window_index != self.last_index + 1:
            self._restart()                       # a new test block, not a loss
        if settings_key != self.settings_key:
            self._restart()
            self.settings_key = settings_key
        self.last_seq, self.last_index = int(sequence), int(window_index)
        self.runs.append(run)
        self.since_ready += 1
        ready = None
        if len(self.runs) == self.n_runs and self.since_ready >= self.stride_runs:
            ready = tuple(self.runs)
            self.since_ready = 0
        return Added(restarted=restarted, lost=lost, ready=ready, before_start=before)
