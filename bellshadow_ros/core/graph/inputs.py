"""What the graph accepts from the network, checked before use: ids, horizons, stations.

Anything on the DDS domain is an input.  The checks here are pure functions returning the
reason a value is refused ("" when it is accepted), so every node refuses the same things with
the same words, and a test can ask without ROS.
"""

from __future__ import annotations

import functools
import re

from ..earth.stations import STATION_ID_PATTERN
from ..units import NS_PER_S

#: Ids that become parts of topic names (satellites, stations): letters, digits and ``_``,
#: starting with a letter.
ID_RE = re.compile(STATION_ID_PATTERN)
#: Sim seconds past the current sim time within which a stamp or window is believed; anything
#: later is refused (a stamp from the far future would make every real one "from the past").
HORIZON_S = 300.0
#: Stations the registry holds at the most (configured and registered): a registration past
#: it is refused.
MAX_STATIONS = 256


def valid_id(text) -> bool:
    """True for a satellite or station id that can be part of a topic name."""
    return isinstance(text, str) and ID_RE.match(text) is not None


def _not_an_id(what: str, x) -> str:
    """The refusal of ``x`` (named ``what``) that is no id."""
    return f"{what} {x!r} is not an id (letters, digits and _, starting with a letter)"


def link_problem(link_id: str, end_a: str, end_b: str, satellites=None) -> str:
    """Why a space-ground link (a row) of a LinkGeometryArray cannot be used ("" when it can):
    both ends must be valid ids, ``link_id`` must be ``<end_a>__<end_b>``, and the satellite
    one of ``satellites`` (the configured constellation) when given."""
    short = all(isinstance(x, str) and len(x) <= 128 for x in (link_id, end_a, end_b))
    why = (_known_ids_problem if short else _ids_problem)(link_id, end_a, end_b)
    if why:
        return why
    if satellites is not None and end_a not in satellites:
        return f"satellite {end_a!r} is not in the configured constellation"
    return ""


def covered_satellites(satellite_ids, row_satellites, satellites=None) -> tuple:
    """``(sorted satellite ids, [why refused])`` a geometry sample covers: its listed
    ``satellite_ids`` that are ids (and of the configured ``satellites`` when given), with the
    satellites of its usable rows ``row_satellites`` (a sample that lists none covers those)."""
    covered, bad = set(row_satellites), []
    for x in satellite_ids:
        if not valid_id(x):
            bad.append(_not_an_id("satellite_ids:", x))
        elif satellites is not None and x not in satellites:
            bad.append(f"satellite_ids: {x!r} is not in the configured constellation")
        else:
            covered.add(x)
    return sorted(covered), bad


def _ids_problem(link_id, end_a, end_b) -> str:
    """The id part of :func:`link_problem`."""
    for what, x in (("end_a", end_a), ("end_b", end_b)):
        if not valid_id(x):
            return _not_an_id(what, x)
    if link_id != f"{end_a}__{end_b}":
        return f"link_id {link_id!r} is not {end_a}__{end_b}"
    return ""


#: :func:`_ids_problem` remembered for short ids (bounded in count and size): a geometry
#: message repeats the same few thousand ids at every step.
_known_ids_problem = functools.lru_cache(maxsize=1 << 14)(_ids_problem)


def column_lengths_problem(lengths) -> str:
    """Why the columns of a columnar message cannot be read as rows ("" when they can): each
    must have as many entries as the first.  ``lengths``: ``(name, entries)`` pairs in
    message order, e.g. ``[("link_id", 4), ("range_m", 3)]`` -> "range_m has 3 entries,
    link_id has 4"."""
    (first, n), *rest = lengths
    for name, m in rest:
        if m != n:
            return f"{name} has {m} entries, {first} has {n}"
    return ""


def future_problem(stamp_ns: int, now_ns: int, what: str = "stamp") -> str:
    """Why a stamp is refused as too far in the future ("" when it is not): later than sim
    time ``now_ns`` plus :data:`HORIZON_S`.  Before sim time starts (``now_ns`` 0) every stamp
    is believed."""
    if now_ns > 0 and stamp_ns > now_ns + int(HORIZON_S * NS_PER_S):
        return (f"{what} {stamp_ns / NS_PER_S:.3f} s is more than {HORIZON_S:g} s after sim "
                f"time {now_ns / NS_PER_S:.3f} s")
    return ""


def merge_stations(configured: dict, received: dict) -> tuple[dict, list]:
    """The stations a node uses: those of the latest /ground_stations message, plus every
    configured station the message lacks (configured stations are not removed from outside);
    returns ``(stations, ids of configured stations the message lacked)``."""
    missing = [sid for sid in configured if sid not in received]
    merged = dict(received)
    for sid in missing:
        merged[sid] = configured[sid]
    return merged, missing
