"""Sim time of the graph: a wall clock scaled by ``time_scale``, and the publication steps due.

The ephemeris node owns sim time; this is its arithmetic, without ROS.
"""

from __future__ import annotations

import time

from ..shard import SHARDED_NODES, base_node_name
from ..units import NS_PER_S

#: How the clock owner's start line gives :attr:`SimClock.started_unix_s` (read by the launcher).
CLOCK_STARTED_MARK = "sim clock started at Unix "


class SimClock:
    """Integer ns since the Unix epoch, starting at ``start_ns`` and running ``time_scale`` sim
    seconds per wall second (``wall``: a monotonic clock in seconds). ``started_unix_s``: the
    Unix time (s, ``unix``) at which it read ``start_ns``, which the clock owner logs so that a
    supervisor can tell how far sim time could have gone."""

    def __init__(self, start_ns: int, time_scale: float, wall=time.monotonic, unix=time.time):
        self._wall = wall
        self._wall0 = wall()
        self.started_unix_s = float(unix())
        self._sim0_ns = int(start_ns)
        self.time_scale = float(time_scale)
        self.held_back_ns = 0        # sim time lost to :meth:`hold` (behind time_scale)

    def now_ns(self) -> int:
        return self._sim0_ns + int((self._wall() - self._wall0) * self.time_scale * NS_PER_S)

    def hold(self, at_ns: int) -> int:
        """Sim time goes on from ``at_ns`` (if earlier than now: the clock owner cannot keep
        up, so sim time runs slower than ``time_scale``; the difference is added to
        :attr:`held_back_ns`); returns sim time now."""
        now = self.now_ns()
        if at_ns < now:
            self.held_back_ns += now - int(at_ns)
            self._wall0, self._sim0_ns = self._wall(), int(at_ns)
            return int(at_ns)
        return now

    def set_time_scale(self, time_scale: float) -> None:
        """Change the scale from now on; sim time stays continuous."""
        now = self.now_ns()
        self._wall0, self._sim0_ns, self.time_scale = self._wall(), now, float(time_scale)


class Publications:
    """Stamps of a publication every ``step_ns`` from ``first_ns``: :meth:`due` gives those that
    sim time has reached, at most ``max_per_call`` (or the call's ``max_count``). The rest wait
    for the next call (``skip`` False: every stamp is published, in order; :attr:`behind`
    says the caller is late, and the clock owner then holds sim time back,
    :meth:`SimClock.hold`), or with ``skip`` True are skipped (counted in ``skipped``)."""

    def __init__(self, first_ns: int, max_per_call: int = 4, skip: bool = False):
        self.next_ns = int(first_ns)
        self.max_per_call = int(max_per_call)
        self.skip = bool(skip)
        self.skipped = 0
        self.behind = False

    def due(self, now_ns: int, step_ns: int, max_count: int | None = None) -> list:
        limit = self.max_per_call if max_count is None else int(max_count)
        out = []
        while self.next_ns <= now_ns and len(out) < limit:
            out.append(self.next_ns)
            self.next_ns += step_ns
        self.behind = self.next_ns <= now_ns
        if self.behind and self.skip:              # cannot keep up: skip ahead, and say so
            behind = (now_ns - self.next_ns) // step_ns + 1
            self.skipped += int(behind)
            self.next_ns += behind * step_ns
        return out


class StartGate:
    """When the clock owner may start sim time: once every node it expects (``expected``:
    fully qualified names, the config's ``launch.nodes`` but itself) is present (the clock
    owner passes the nodes subscribed to the state it publishes) and the
    readers of its link geometry (at least one when it expects nobody) have been matched and
    unchanged for ``stable_s`` wall seconds (discovery of the others is not instant: sim time
    that runs before they listen is lost to them), or after ``limit_s`` (``short_limit_s``
    when it expects nobody).
    :meth:`ready` is asked with what the graph shows now."""

    def __init__(self, expected, limit_s: float, short_limit_s: float = 2.0,
                 stable_s: float = 0.5, wall=time.monotonic, shards: int = 1):
        self.expected = set(expected)
        self.shards = int(shards)
        self.limit_s = float(limit_s if self.expected else min(limit_s, short_limit_s))
        self.stable_s = float(stable_s)
        self._wall = wall
        self.t0 = wall()
        self._last = None
        self._since = self.t0

    def waited_s(self) -> float:
        return self._wall() - self.t0

    def missing(self, present) -> list:
        """The expected nodes not ``present``, sorted. With ``shards`` N > 1 a sharded kind
        (:data:`..shard.SHARDED_NODES`) is present whole or as all of its N shards
        (``<kind>_shard<k>of<N>``: a shard that starts late would lose the first sim seconds
        of its links); another node as itself or as any shard of it."""
        exact = set(present)
        kinds = exact | {base_node_name(n) for n in exact}
        out = []
        for name in self.expected:
            if self.shards > 1 and name.rsplit("/", 1)[-1] in SHARDED_NODES:
                ok = name in exact or all(f"{name}_shard{k}of{self.shards}" in exact
                                          for k in range(1, self.shards + 1))
            else:
                ok = name in kinds
            if not ok:
                out.append(name)
        return sorted(out)

    def ready(self, present, readers: int, matched: int) -> tuple[bool, str]:
        """``(ready, what it waited for)`` given the node names ``present`` in the graph and
        the geometry publisher's ``readers`` (as the graph shows them) and ``matched``."""
        now = self._wall()
        missing = self.missing(present)
        state = (tuple(missing), readers, matched)
        if state != self._last:
            self._last, self._since = state, now
        if now - self.t0 >= self.limit_s:
            what = (f"nodes {', '.join(missing)} not seen" if missing else
                    f"{readers} reader(s), {matched} matched")
            return True, f"started after {self.limit_s:g} s without them ({what})"
        # every reader of the geometry matched; at least one when nobody else is expected (a
        # graph of nodes that read no geometry, ephemeris and shadow, starts with them)
        ok = not missing and matched >= readers and (readers >= 1 or self.expected) \
            and now - self._since >= self.stable_s
        return ok, (f"after {now - self.t0:.1f} s: {readers} reader(s) of the link geometry"
                    + (f", nodes {', '.join(sorted(self.expected))}" if self.expected else ""))
