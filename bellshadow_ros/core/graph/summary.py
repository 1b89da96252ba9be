"""What a run found, in numbers: per link its Bell tests, per scenario its largest shadow.

The recorder feeds every Bell test and every shadow it records into a :class:`RunSummary`
(each test once: the first time its link and sim time are seen) and writes
:meth:`RunSummary.to_dict` next to its recording; ``bellshadow launch`` prints
:func:`format_summary` of it when the graph ends.

Per link: tests run and passed, the longest passing stretch (consecutive tests in sim-time
order, with its first and last test's sim time), the best ``S_mean - n_sigma s_sigma`` of
the tests with every run defined and when, the mean QBER over the tests that have one.
Per scenario: the largest Bell-shadow area at
one instant (summed over the satellites' shadows of that instant) and when.
With a bag (``recorder.bag_path``): its messages, and per window topic (a link's counts or
clicks) the windows published (the link emulators' own tally, ``tally``: whether every
emulator's final one arrived), those in the bag and those dropped (never heard: a gap in the
sequence numbers, after the last one heard, or a topic never heard; heard and not written: the
writer's queue was full, or the bag closed first).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

from ..earth.time import unix_ns_to_utc


@dataclass
class _Link:
    tests: dict = field(default_factory=dict)    # sim ns -> (passed, margin, qber)


class RunSummary:
    """Accumulates a run's Bell tests and shadows (sim times in ns since the Unix epoch)."""

    def __init__(self):
        self._links: dict[str, _Link] = {}
        self._areas: dict[str, dict[int, float]] = {}   # scenario -> sim ns -> area m^2
        self._bag = None

    def bell_test(self, link_id: str, unix_ns: int, passed: bool, s_mean: float,
                  s_sigma: float, n_sigma: float, qber: float, n_undefined_runs: int = 0) -> bool:
        """One test; False (not counted) for a repeat of the link's test at that sim time. A
        test with undefined runs has no ``S - n sigma`` (its defined runs' mean is not the
        test's)."""
        link = self._links.setdefault(link_id, _Link())
        if int(unix_ns) in link.tests:
            return False
        margin = (float(s_mean) - float(n_sigma) * float(s_sigma) if not n_undefined_runs
                  else math.nan)
        link.tests[int(unix_ns)] = (bool(passed), margin if math.isfinite(margin) else None,
                                    float(qber) if math.isfinite(qber) else None)
        return True

    def shadow(self, scenario: str, unix_ns: int, shadow_area_m2: float) -> None:
        """One satellite's (or the constellation's) shadow area at ``unix_ns``."""
        by_t = self._areas.setdefault(scenario, {})
        by_t[int(unix_ns)] = by_t.get(int(unix_ns), 0.0) + float(shadow_area_m2)

    def bag(self, path: str, messages: int, dropped_messages: int, windows: dict,
            tally: bool = False, tally_heard: bool = False) -> None:
        """The bag of the run: ``messages`` written, ``dropped_messages`` not, and per window
        topic ``{"published": n, "recorded": n, "dropped": n, ...}`` (windows published, in
        the bag, not in it: :meth:`.viz.bag.BagLog.window_counts`). ``tally``: the windows
        published are every link emulator's final count; else, with ``tally_heard``, an
        emulator's last periodic count (it was killed, or its stop was not heard), without it
        the sequence numbers heard alone."""
        self._bag = {"path": path, "messages": int(messages),
                     "dropped_messages": int(dropped_messages),
                     "tally": bool(tally),
                     "published_from": ("final tally" if tally else "periodic tally"
                                        if tally_heard else "sequence numbers"),
                     "windows_published": sum(w.get("published", 0) for w in windows.values()),
                     "windows_recorded": sum(w["recorded"] for w in windows.values()),
                     "windows_dropped": sum(w["dropped"] for w in windows.values()),
                     "windows": {t: dict(w) for t, w in sorted(windows.items())}}

    def to_dict(self) -> dict:
        """The summary as plain data (JSON): ``links`` by id, ``shadows`` by scenario and, of a
        run recorded to a bag, ``bag``."""
        links = {}
        for lid in sorted(self._links):
            items = sorted(self._links[lid].tests.items())
            passed = [p for _, (p, _, _) in items]
            best = max(((m, t) for t, (_, m, _) in items if m is not None), default=None)
            qbers = [q for _, (_, _, q) in items if q is not None]
            run, best_run, start, best_span = 0, 0, None, (None, None)
            for t, (p, _, _) in items:
                if p:
                    run += 1
                    start = t if run == 1 else start
                    if run > best_run:
                        best_run, best_span = run, (start, t)
                else:
                    run = 0
            links[lid] = {
                "tests": len(items), "passed": sum(passed),
                "longest_passing_run": best_run,
                "longest_passing_from_utc": _utc(best_span[0]),
                "longest_passing_to_utc": _utc(best_span[1]),
                "best_margin": None if best is None else best[0],
                "best_margin_utc": None if best is None else _utc(best[1]),
                "mean_qber": sum(qbers) / len(qbers) if qbers else None,
                "first_test_utc": _utc(items[0][0]) if items else None,
                "last_test_utc": _utc(items[-1][0]) if items else None}
        shadows = {}
        for sc in sorted(self._areas):
            t, a = max(self._areas[sc].items(), key=lambda kv: (kv[1], -kv[0]))
            shadows[sc] = {"snapshots": len(self._areas[sc]), "peak_area_km2": a / 1e6,
                           "peak_utc": _utc(t)}
        out = {"links": links, "shadows": shadows}
        if self._bag is not None:
            out["bag"] = self._bag
        return out

    def write(self, path: str) -> None:
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.to_dict(), f, indent=1, allow_nan=False)


def summary_path(rrd_path: str) -> str:
    """Where a recorder writes the summary of its run: ``out/x.rrd`` -> ``out/x.summary.json``."""
    stem, _ = os.path.splitext(rrd_path)
    return stem + ".summary.json"


def _utc(ns):
    return None if ns is None else unix_ns_to_utc(int(ns))


def format_summary(d: dict) -> str:
    """The summary of :meth:`RunSummary.to_dict` as text tables (one line per link, one per
    shadow scenario)."""
    lines = []
    links = d.get("links", {})
    if links:
        w = max(len(k) for k in links)
        lines.append(f"  {'link':<{w}}  passed/tests  longest passing run          best S-n*sigma"
                     "                    mean QBER")
        for lid, v in links.items():
            run = (f"{v['longest_passing_run']} ({_hms(v['longest_passing_from_utc'])}-"
                   f"{_hms(v['longest_passing_to_utc'])})" if v["longest_passing_run"] else "0")
            best = ("-" if v["best_margin"] is None else
                    f"{v['best_margin']:.3f} at {_hms(v['best_margin_utc'])}")
            q = "-" if v["mean_qber"] is None else f"{v['mean_qber']:.4f}"
            lines.append(f"  {lid:<{w}}  {v['passed']:>6}/{v['tests']:<5}  {run:<27}  "
                         f"{best:<32}  {q}")
    else:
        lines.append("  no Bell tests were recorded")
    for sc, v in d.get("shadows", {}).items():
        lines.append(f"  shadow {sc}: peak {v['peak_area_km2']:.0f} km^2 at "
                     f"{_hms(v['peak_utc'])} ({v['snapshots']} snapshots)")
    bag = d.get("bag")
    if bag:
        src = "" if bag.get("tally", True) else \
            f" (by the {bag.get('published_from', 'sequence numbers')}: no final tally)"
        lines.append(f"  bag {bag['path']}: {bag['messages']} messages; of "
                     f"{bag.get('windows_published', '?')} windows published{src}, "
                     f"{bag['windows_recorded']} recorded, {bag['windows_dropped']} dropped "
                     f"({bag['dropped_messages']} messages not written)")
        for topic, w in bag["windows"].items():
            if w["dropped"]:
                lines.append(f"    {topic}: {w['recorded']} recorded, {w['dropped']} dropped "
                             f"({w.get('missed', 0)} never heard, {w.get('overflow', 0)} "
                             "not written)")
    return "\n".join(lines)


def _hms(utc):
    """``HH:MM:SS`` of an ISO 8601 UTC time (the run's date is in the JSON)."""
    return "?" if not utc else utc[11:19]
