"""The end of a run without ROS: a producer finishing the windows due up to the run's end
(:class:`RunFinish`), and what a node has yet to receive of its producers' windows by their
tallies (:class:`InputTally`).

At the end of a run the clock owner announces the sim time it ended at (``run_end``); each
producer (link emulator, coincidence) then finishes every window due up to it, bounded in
wall time, before it exits; a consumer at its stop takes what its producers' final tallies
say they sent, bounded too.
"""

from __future__ import annotations

import time

#: Wall seconds a producer has, after the run's end is announced, to finish its windows.
FINISH_S = 120.0
#: Wall seconds a consumer has, at its stop, to take the windows its producers' final tallies
#: name (they are in its readers' queues: its producers had them acknowledged).
DRAIN_S = 10.0


class RunFinish:
    """A producer's finish: started at the run's end ``end_ns`` (sim ns) and bounded by
    ``bound_s`` wall seconds; :meth:`over` says whether the bound has passed."""

    def __init__(self, end_ns: int, bound_s: float = FINISH_S, clock=time.monotonic):
        self.end_ns, self.bound_s, self._clock = int(end_ns), float(bound_s), clock
        self.t0 = clock()

    def waited_s(self) -> float:
        return self._clock() - self.t0

    def over(self) -> bool:
        return self.waited_s() >= self.bound_s

    def left_line(self, what: str, left: int) -> str:
        """The warning of a finish cut by its bound: ``left`` of ``what`` not finished."""
        return (f"the run ended; {left} {what} due up to its end were not finished within "
                f"{self.bound_s:g} s: they are lost")


class InputTally:
    """The windows a node's producers published per topic (their tallies: ``WindowTally``,
    the newest of each producer node) against those it received (:meth:`received`).
    :meth:`complete`: every producer heard has sent its final tally and every window it names
    was received (``require``: producer node names, or shards of them, whose final tally must
    be among them)."""

    def __init__(self):
        self.published = {}      # producer node -> (final, {topic: windows published})
        self.got = {}            # topic -> windows received

    def tally(self, node: str, final: bool, topics, windows) -> None:
        """A producer's tally (the newest replaces the one before)."""
        known = self.published.get(node)
        if known is not None and known[0] and not final:
            return                               # a late non-final tally after the final
        self.published[node] = (bool(final), dict(zip(topics, (int(w) for w in windows))))

    def received(self, topic: str, windows: int = 1) -> None:
        self.got[topic] = self.got.get(topic, 0) + int(windows)

    def missing(self, topics=None) -> int:
        """Windows the tallies name that were not received (on ``topics`` only, if given)."""
        want = {}
        for _, counts in self.published.values():
            for topic, n in counts.items():
                want[topic] = want.get(topic, 0) + n
        return sum(max(0, n - self.got.get(topic, 0)) for topic, n in want.items()
                   if topics is None or topic in topics)

    def complete(self, require=(), topics=None) -> bool:
        finals = [node for node, (final, _) in self.published.items() if final]
        if len(finals) < len(self.published):
            return False
        for who in require:
            if not any(n == who or n.startswith(f"{who}_shard") for n in finals):
                return False
        return self.missing(topics) == 0
