"""Bell tests assembled from a link's stream of per-window tables (docs/physics.md §4).

Which windows form a test is a function of the schedule alone, never of arrival timing: the
tests lie on a fixed grid of window indices.  With a test period (``test_period_s > 0``) the
test of a period is its ``n_runs`` active windows; with continuous acquisition test ``j``
holds windows ``j * stride_runs`` to ``j * stride_runs + n_runs - 1`` (``stride_runs`` =
``n_runs``: consecutive blocks; smaller: rolling tests).  A test is made when every one of its
windows arrived with consecutive sequence numbers and the same analyser settings; otherwise it
is not made, and the windows that arrived for it and for no other test are counted
(``Added.unused``): a reader that starts late or restarts, a sequence gap, a publisher restart
or a settings change costs the tests it touches, never shifts the following ones.

A sequence gap is counted as lost windows; a smaller sequence number on a later window means
its publisher restarted (with a schedule, the active windows between the last window before
the restart and the first after it are counted as lost: the outage is visible).  A sequence
number may not run ahead of the schedule (more windows lost than active windows passed:
refused).  The first window a link's assembly sees with sequence number s > 0 had s windows
before it that this assembly never saw (its node restarted, or started late): they are
counted as lost too (``Added.before_start``).  Active windows passed without a sequence number
spent on them were never published (``Added.unpublished``: the link was out of sight, or its
publisher skipped them).
"""

from __future__ import annotations

import collections
from typing import NamedTuple

import numpy as np


def settings_key(settings) -> tuple:
    """What a link's windows must share to be in one test: their analyser settings (a
    :class:`..physics.bell.Settings`), as a key of :meth:`LinkTestAssembly.add`."""
    return (settings.angles_a_deg, settings.angles_b_deg, settings.chsh_a, settings.chsh_b,
            settings.key_a, settings.key_b)


class Added(NamedTuple):
    """What one window did to a link's tests."""
    refused: str = ""          # why the window was not used ("" when it was)
    restarted: bool = False    # its publisher restarted (sequence went back)
    lost: int = 0              # windows lost before it (sequence gap)
    ready: tuple | None = None  # the runs of a test that is now complete, oldest first
    before_start: int = 0      # of ``lost``: windows published before the first one seen
    unused: int = 0            # windows received before it that can be in no test any more
    unpublished: int = 0       # active windows before it its publisher never sent


class _Held(NamedTuple):
    index: int     # window index
    pos: int       # position on the test grid (see :meth:`LinkTestAssembly.grid`)
    run: object    # the caller's payload
    used: list     # [True] once the window is in a test


class LinkTestAssembly:
    """The tests of one link on the schedule's grid: feed windows in arrival order with
    :meth:`add` (``schedule``: a :class:`WindowSchedule`; None: continuous windows)."""

    def __init__(self, n_runs: int, stride_runs: int | None = None, schedule=None):
        self.n_runs = int(n_runs)
        self.stride_runs = int(stride_runs or n_runs)
        self.runs = collections.deque()     # _Held: consecutive windows of one grid block
        self.last_seq = None
        self.last_index = None
        self.windows_lost = 0
        self.windows_unused = 0
        self.settings_key = None
        self.schedule = schedule
        self.period = schedule.period_windows if schedule is not None else 0

    # ------------------------------------------------------------------ the grid
    def grid(self, k: int) -> tuple:
        """``(block, position)`` of window ``k``: tests never span blocks (periods)."""
        if self.period:
            return divmod(int(k), self.period)
        return 0, int(k)

    def test_end(self, pos: int) -> bool:
        """The window at grid position ``pos`` is the last of a test."""
        if self.period:
            return pos == self.n_runs - 1
        return pos + 1 >= self.n_runs and (pos + 1 - self.n_runs) % self.stride_runs == 0

    def in_a_test(self, pos: int) -> bool:
        """Some test holds grid position ``pos`` (not so between tests when stride > n)."""
        if self.period:
            return pos < self.n_runs
        return pos % self.stride_runs < self.n_runs or self.stride_runs <= self.n_runs

    def _active_before(self, k: int) -> int:
        return self.schedule.active_before(k) if self.schedule is not None else max(int(k), 0)

    def _active_between(self, a: int, b: int) -> int:
        return max(0, self._active_before(b) - self._active_before(int(a) + 1))

    # ------------------------------------------------------------------ held windows
    def _drop(self, held: _Held) -> int:
        """1 if ``held`` leaves without having been in a test it belonged to."""
        return int(not held.used[0] and self.in_a_test(held.pos))

    def _restart(self) -> int:
        unused = sum(self._drop(h) for h in self.runs)
        self.runs.clear()
        return unused

    def add(self, window_index: int, sequence: int, settings_key, run) -> Added:
        """Take window ``window_index`` (sequence number ``sequence``, settings ``settings_key``,
        payload ``run``: whatever the caller tests later, e.g. its table)."""
        k, sequence = int(window_index), int(sequence)
        if self.last_index is not None and k <= self.last_index:
            return Added(refused=f"window from the past: window {k} (sequence "
                                 f"{sequence}) after window {self.last_index}")
        passed = None if self.last_index is None else self._active_between(self.last_index, k)
        if self.last_seq is not None and sequence - self.last_seq - 1 > passed:
            return Added(refused=f"sequence {sequence} jumps further than window {k}"
                                 f" (after sequence {self.last_seq}, window {self.last_index}):"
                                 " more windows lost than windows passed")
        if self.last_index is None and sequence > self._active_before(k):
            return Added(refused=f"sequence {sequence} is larger than its window index "
                                 f"{k}: more windows than the schedule has")
        restarted = self.last_seq is not None and sequence <= self.last_seq
        lost = before = unpublished = unused = 0
        if self.last_index is None:               # the first window this assembly sees
            lost = before = sequence
        elif restarted:
            # the publisher restarted: the active windows it did not publish are lost
            lost = passed if self.schedule is not None else 0
            unused += self._restart()
        else:
            lost = sequence - self.last_seq - 1
            unpublished = passed - lost
            if lost or unpublished:
                unused += self._restart()
        self.windows_lost += lost
        block, pos = self.grid(k)
        if self.runs and self.grid(self.runs[-1].index)[0] != block:
            unused += self._restart()             # a new block (period): not a loss
        if settings_key != self.settings_key:
            unused += self._restart()
            self.settings_key = settings_key
        self.last_seq, self.last_index = sequence, k
        self.runs.append(_Held(k, pos, run, [False]))
        while len(self.runs) > self.n_runs:
            unused += self._drop(self.runs.popleft())
        ready = None
        if self.test_end(pos) and len(self.runs) == self.n_runs \
                and self.runs[0].pos == pos - self.n_runs + 1:
            ready = tuple(h.run for h in self.runs)
            for h in self.runs:
                h.used[0] = True
        self.windows_unused += unused
        return Added(restarted=restarted, lost=lost, ready=ready, before_start=before,
                     unused=unused, unpublished=unpublished)

    def add_consecutive(self, ks, seqs, settings_key, runs):
        """:meth:`add` of windows ``ks`` (sequence numbers ``seqs``, payloads ``runs``) at once,
        when they continue the link's stream with nothing between them: a test period's
        schedule, the next sequence numbers, the next active windows, the same settings.
        ``(ready, unused)``: the runs of each test completed, oldest first, and the windows
        left in no test -- what :meth:`add` one by one gives (its Added then carry nothing
        else); None when the windows do not continue the stream so (add them one by one)."""
        n = len(ks)
        if not n or not self.period or self.last_index is None or \
                settings_key != self.settings_key:
            return None
        ks = np.asarray(ks, dtype=np.int64)
        seqs = np.asarray(seqs, dtype=np.int64)
        if seqs[0] != self.last_seq + 1 or bool(np.any(np.diff(seqs) != 1)):
            return None
        prev = np.concatenate([np.array([self.last_index], np.int64), ks[:-1]])
        blocks, pos = np.divmod(ks, self.period)
        if bool(np.any(ks <= prev)) or bool(np.any(pos >= self.n_runs)):
            return None

        def active_before(k):       # WindowSchedule.active_before, on arrays (k >= 0)
            full, part = np.divmod(k, self.period)
            return full * self.n_runs + np.minimum(part, self.n_runs)
        if bool(np.any(active_before(ks) != active_before(prev + 1))):
            return None             # active windows between them were not published
        ready, unused = [], 0
        held = list(self.runs)      # the current block's windows (consecutive positions)
        held_block = self.grid(held[-1].index)[0] if held else None
        cuts = (np.flatnonzero(np.diff(blocks)) + 1).tolist()
        bounds = [0, *cuts, n]
        for g, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
            if held and held_block != int(blocks[a]):
                unused += sum(self._drop(h) for h in held)      # a new block: _restart
                held = []
            held_block = int(blocks[a])
            first_pos = held[0].pos if held else int(pos[a])
            complete = int(pos[b - 1]) == self.n_runs - 1 and first_pos == 0 and \
                len(held) + b - a == self.n_runs
            if complete:
                ready.append(tuple(h.run for h in held) + tuple(runs[a:b]))
                for h in held:
                    h.used[0] = True
            if g < len(bounds) - 2:  # the next block follows: these leave now
                if not complete:
                    unused += sum(self._drop(h) for h in held) + (b - a)
                held = []
            else:
                held += [_Held(int(ks[i]), int(pos[i]), runs[i], [complete])
                         for i in range(a, b)]
        self.runs = collections.deque(held)
        self.last_seq, self.last_index = int(seqs[-1]), int(ks[-1])
        self.windows_unused += unused
        return ready, unused
