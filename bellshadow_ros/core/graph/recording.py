"""What the recorder keeps without ROS: when its bag's drain at the stop ends
(:func:`drain_over`), the bag's window totals and their lines (:func:`window_totals`,
:func:`bag_values`, :func:`bag_stop_line`), its message counters (:class:`RecorderStats`) and
the links the emulators plan, whose window topics it records (:class:`PlanFollower`).

The bag itself (``viz.bag.BagLog``) is read through what it offers: ``tally_state``,
``all_heard()``, ``window_counts()`` and its message counts.
"""

from __future__ import annotations

import re
import time

from .inputs import covered_satellites
from .plan import plan_links

#: At stop, the bag's subscriptions are still taken until every emulator's final tally is in
#: and each window it counts heard, or none has had a message for BAG_IDLE_S (BAG_IDLE_FINAL_S
#: once the final tallies are in: what is missing is then known to be on its way), at most
#: BAG_DRAIN_S; then the writer has BAG_CLOSE_S to write what is queued (the rest is counted
#: as dropped). While an emulator's tally was heard and its final one not yet, idleness does
#: not end the drain: the emulators stop before the recorder, so a final tally still missing
#: is in the tally thread's queue (on a loaded machine that thread is late), or its emulator
#: was killed. Together within the launcher's RECORDER_FINISH_S.
BAG_IDLE_S = 0.2
BAG_IDLE_FINAL_S = 0.5
BAG_DRAIN_S = 5.0
BAG_CLOSE_S = 2.0
#: Wall time one call may spend making subscriptions (the rest waits for the next call).
BAG_SUBSCRIBE_S = 0.2

#: How the windows published are known, by the bag's ``tally_state``.
TALLY_NOTE = {"final": "every emulator's final tally",
              "periodic": "an emulator's final tally missing: its last periodic one",
              "none": "no emulator tally heard: by the sequence numbers heard"}


def drain_over(now_s: float, drain_by_s: float, heard_s: float, tally_state: str,
               all_heard) -> bool:
    """Whether the bag's drain at the stop ends at wall time ``now_s``: past ``drain_by_s``;
    or every final tally in and each window it counts heard (``all_heard()``, asked only
    then); or no message since ``heard_s`` for BAG_IDLE_S (BAG_IDLE_FINAL_S once the tallies
    are final), but never while a tally was heard and its final one not yet (``periodic``)."""
    final = tally_state == "final"
    idle = now_s - heard_s > (BAG_IDLE_FINAL_S if final else BAG_IDLE_S)
    return now_s > drain_by_s or (final and all_heard()) or (idle and tally_state != "periodic")


def window_totals(windows: dict) -> dict:
    """The sums over the topics of a bag's ``window_counts()``: windows ``published``,
    ``recorded``, ``dropped``, ``unheard`` and ``overflow``."""
    keys = ("published", "recorded", "dropped", "unheard", "overflow")
    return {k: sum(w[k] for w in windows.values()) for k in keys}


def bag_values(bag) -> dict:
    """The bag's diagnostic values: messages, queue, drops, errors, the tally state, the
    window totals and the (at most 50) window topics with drops, named ``bag_dropped TOPIC``."""
    windows = bag.window_counts()
    dropped = {t: w["dropped"] for t, w in windows.items() if w["dropped"]}
    total = window_totals(windows)
    values = dict(
        bag_messages=bag.count, bag_queued=bag.queued,
        bag_dropped_messages=bag.dropped_messages, bag_errors=bag.errors,
        bag_last_error=bag.last_error, bag_tally=bag.tally_state,
        bag_windows_published=total["published"], bag_windows_recorded=total["recorded"],
        bag_windows_dropped=sum(dropped.values()), bag_windows_unheard=total["unheard"],
        bag_windows_overflow=total["overflow"])
    values.update({f"bag_dropped {t}": n for t, n in sorted(dropped.items())[:50]})
    return values


def bag_stop_line(path, count: int, windows: dict, tally_state: str, elapsed_s: float) -> str:
    """The recorder's log line of a finished bag: its messages and windows."""
    total = window_totals(windows)
    return (f"bag {path}: {count} messages; of {total['published']} windows published "
            f"({TALLY_NOTE[tally_state]}), {total['recorded']} recorded, "
            f"{total['dropped']} dropped; finished {elapsed_s:.1f} s after the stop")


class RecorderStats:
    """The recorder's counters: ``counts`` (messages recorded, errors), the last error, and
    per diagnostics period the lag of what was logged behind /clock and the busy fraction."""

    def __init__(self, clock=time.monotonic):
        self.counts = {"messages": 0, "errors": 0}
        self.last_error = ""
        self._clock = clock
        self._lags_s = []
        self._busy_s = 0.0
        self._busy_t0 = clock()

    def error(self, text: str) -> None:
        """Count one error; ``text`` is the last error."""
        self.counts["errors"] += 1
        self.last_error = text

    def handled(self, busy_s: float, lag_s: float | None = None, topic: str = "") -> None:
        """One message recorded, ``busy_s`` wall seconds spent on it; ``lag_s``: how far
        behind /clock its data was, sim seconds (None: not a timed stream)."""
        self.counts["messages"] += 1
        if lag_s is not None:
            self._lags_s.append((lag_s, topic))
        self._busy_s += busy_s

    def period_values(self) -> dict:
        """The lag and busy values of the period since the last call (and a new period)."""
        lags, self._lags_s = self._lags_s, []
        t = self._clock()
        busy = self._busy_s / max(t - self._busy_t0, 1e-9)
        self._busy_s, self._busy_t0 = 0.0, t
        return dict(logged_lag_mean_s=f"{sum(x for x, _ in lags) / len(lags):.3f}"
                    if lags else "nan",
                    logged_lag_max_s=f"{max(lags)[0]:.3f}" if lags else "nan",
                    logged_lag_max_topic=max(lags)[1] if lags else "",
                    busy_fraction=f"{busy:.3f}")


_LINK_ID = re.compile(r"^[A-Za-z0-9_]{1,200}$")


class PlanFollower:
    """The links the emulators plan (the same rule, :func:`core.graph.plan.plan_links` with
    the ``link_emulator`` section ``le``), followed from the link ids a geometry names and the
    stations (their ids and hardware-in-the-loop modes)."""

    def __init__(self, le: dict):
        self.le = le
        self.satellites: list = []
        self._key = None
        self._link_ids = None       # the last geometry's link ids (most samples repeat them)

    def update(self, link_ids, stations, satellite_ids=()) -> tuple:
        """``(specs, error)``: the plan's LinkSpecs when the satellites (those the geometry
        covers, ``satellite_ids``, and those its ``link_ids`` name) or the stations changed
        (None when not; ``[]`` and the reason when the plan refuses them, as the emulators
        do at start-up), and "" or that reason."""
        stations = list(stations)
        ids = (list(link_ids), list(satellite_ids))
        if ids != self._link_ids:   # 100 000 ids: compared in 2 ms, parsed in 120 ms
            self._link_ids = ids
            self.satellites, _ = covered_satellites(
                ids[1], {lid.split("__")[0] for lid in ids[0] if _LINK_ID.match(lid)})
        key = (tuple(self.satellites), tuple(sorted(
            (s.id, s.hardware_in_the_loop) for s in stations)))
        if key == self._key:
            return None, ""
        self._key = key
        try:
            return plan_links(self.le, self.satellites, stations), ""
        except ValueError as e:
            return [], f"link plan: {e}"
