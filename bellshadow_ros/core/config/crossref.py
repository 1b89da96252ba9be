"""Cross-references of a loaded configuration: what one key says about the others.

The schema checks each value on its own; :func:`check_references` checks what they say about
each other, on the validated dicts, as the last step of :func:`.load.load_config` -- so that
``bellshadow check`` and every node refuse the same configurations, with the file and the
dotted key (``config.yaml: link_emulator.swap_pairs[0]: unknown station 'bostn' (known: nyc,
boston)``), instead of a node crashing, hanging or silently ignoring a key:

* ``time``: the whole run (``start_utc`` + ``duration_s``) in ROS time (until 2038-01-19);
* ``launch.nodes``: at least one node, each once (two ``ephemeris`` are two clock owners);
* stations named by ``link_emulator`` (pairs, ``uplink_stations``, ``click_links``) and
  ``shadow.reference_station``: station ids (letters, digits and ``_``); a station that is not
  configured may register at run time, and the nodes say at start-up which ones they wait
  for (:func:`waiting_stations`);
* satellites named by ``link_emulator.satellite_ids`` and ``click_links`` (``<sat>__<station>``
  or ``<sat>__<station_a>__<station_b>``): the constellation's (computed only when a key
  names one: that reads the TLE files);
* ``link_emulator.test_period_s``: room for ``bell.n_runs`` windows of ``bell.t_acq_s``;
* ``shadow.grid_step_deg``: 180 / step whole, at most :data:`.limits.MAX_GRID_CELLS` cells;
* ``recorder.rrd_path``: not a directory.

:func:`check_recording` checks what only starting a recording needs: ``recorder.bag_path``
must not exist yet (a bag is written anew). ``bellshadow check``, ``bellshadow launch`` (with
the recorder) and the recorder node call it; loading does not (a replay reads that bag with
the same file, and the other nodes of a run load it after the recorder made its bag).

The schedule's rule is this module's (:func:`acquisition_ns`, :func:`period_windows`), which
``graph/schedule.py`` ``WindowSchedule.from_config`` calls; the others restate those of the
code that relies on them (``graph/plan.py`` ``parse_pairs`` and link ids, ``earth/grid.py``
``make_grid``); the satellite ids are the ephemeris model's own.
"""

from __future__ import annotations

import os
import re

from ..earth.grid import grid_cells
from ..earth.stations import STATION_ID_PATTERN
from ..earth.time import ROS_TIME_MAX_UNIX_S, ROS_TIME_MAX_UTC, utc_to_unix_ns
from ..fields import echo
from ..physics.scenarios import SUBSATELLITE
from ..units import NS_PER_S
from .errors import ConfigError
from .limits import MAX_GRID_CELLS
from .satellites import satellites_from_config
from .schema import NODE_NAMES

_ID = re.compile(STATION_ID_PATTERN)


def _known(names) -> str:
    names = sorted(names)
    if not names:
        return "none configured"
    shown = ", ".join(echo(n, 40).strip("'") for n in names[:8])
    return shown + (f", ... ({len(names)} in all)" if len(names) > 8 else "")


def _time(cfg: dict, path: str) -> None:
    t = cfg["time"]
    if t["duration_s"] > 0:
        end_s = utc_to_unix_ns(t["start_utc"]) // NS_PER_S + t["duration_s"]
        if end_s > ROS_TIME_MAX_UNIX_S:
            raise ConfigError(f"{path}: time.duration_s: {t['duration_s']:g} s from "
                              f"time.start_utc ends after {ROS_TIME_MAX_UTC}: ROS time "
                              "(int32 seconds since the Unix epoch) wraps there")


def _launch(cfg: dict, path: str) -> None:
    nodes = cfg["launch"]["nodes"]
    if not nodes:
        raise ConfigError(f"{path}: launch.nodes: empty: give at least one node (known: "
                          f"{', '.join(NODE_NAMES)})")
    for i, name in enumerate(nodes):
        if name in nodes[:i]:
            raise ConfigError(f"{path}: launch.nodes[{i}]: {name!r} is listed twice (each node "
                              "runs once; ephemeris owns the clock)")


def _pair_problem(pair: str, stations) -> str | None:
    parts = pair.split(":")
    if len(parts) != 2 or not all(parts) or parts[0] == parts[1]:
        return f"{echo(pair)} must be two different station ids 'a:b'"
    for sid in parts:
        if sid not in stations and not _ID.match(sid):
            return f"{echo(sid)} in {echo(pair)} is not a station id"
    return None


def _stations(cfg: dict, path: str) -> None:
    stations = {st["id"] for st in cfg["ground_stations"]}
    le = cfg["link_emulator"]
    for key in ("double_downlink_pairs", "swap_pairs"):
        for i, pair in enumerate(le[key]):
            problem = _pair_problem(pair, stations)
            if problem:
                raise ConfigError(f"{path}: link_emulator.{key}[{i}]: {problem}")
    for i, sid in enumerate(le["uplink_stations"]):
        if sid not in stations and not _ID.match(sid):
            raise ConfigError(f"{path}: link_emulator.uplink_stations[{i}]: {echo(sid)} is not "
                              "a station id")
    ref = cfg["shadow"]["reference_station"]
    if ref != SUBSATELLITE and ref not in stations and not _ID.match(ref):
        raise ConfigError(f"{path}: shadow.reference_station: {echo(ref)} is neither a station "
                          f"id nor {SUBSATELLITE}")


def waiting_stations(cfg: dict) -> list:
    """Station ids the ``link_emulator`` section or ``shadow.reference_station`` name that
    are not configured: they take effect once such a station registers."""
    stations = {st["id"] for st in cfg["ground_stations"]}
    le = cfg["link_emulator"]
    named = [s for key in ("double_downlink_pairs", "swap_pairs") for p in le[key]
             for s in p.split(":")]
    named += list(le["uplink_stations"]) + [cfg["shadow"]["reference_station"]]
    named += [p for lid in le["click_links"] for p in lid.split("__")[1:]]
    return sorted({s for s in named if s not in stations and s != SUBSATELLITE})


def _link_problem(link_id: str, sats, stations) -> str | None:
    """Why ``link_id`` names no link of these satellites and stations (None: it does)."""
    parts = link_id.split("__")
    for i in range(1, len(parts)):   # ids may hold "__" themselves: try every split
        if "__".join(parts[:i]) not in sats:
            continue
        rest = parts[i:]
        if "__".join(rest) in stations or any(
                "__".join(rest[:j]) in stations and "__".join(rest[j:]) in stations
                for j in range(1, len(rest))):
            return None
    if len(parts) not in (2, 3) or not all(parts):
        return (f"{echo(link_id)} is not a link id <satellite>__<station> or "
                "<satellite>__<station_a>__<station_b>")
    if parts[0] not in sats:
        return f"unknown satellite {echo(parts[0])} in {echo(link_id)} (known: {_known(sats)})"
    bad = [p for p in parts[1:] if p not in stations and not _ID.match(p)]
    if bad:
        return f"{echo(bad[0])} in {echo(link_id)} is not a station id"
    return None


def _satellites(cfg: dict, path: str) -> None:
    le = cfg["link_emulator"]
    if not (le["satellite_ids"] or le["click_links"]):
        return
    # The ephemeris model's own satellite list (TLE files read, patterns built).
    sats = {s.id for s in satellites_from_config(cfg)}
    stations = {st["id"] for st in cfg["ground_stations"]}
    for i, sid in enumerate(le["satellite_ids"]):
        if sid not in sats:
            raise ConfigError(f"{path}: link_emulator.satellite_ids[{i}]: unknown satellite "
                              f"{echo(sid)} (known: {_known(sats)})")
    for i, link_id in enumerate(le["click_links"]):
        problem = _link_problem(link_id, sats, stations)
        if problem:
            raise ConfigError(f"{path}: link_emulator.click_links[{i}]: {problem}")


def acquisition_ns(cfg: dict) -> int:
    """``bell.t_acq_s`` in whole nanoseconds: the length of every acquisition window, the one
    home of the quantity (the schedule's, a window's physics' and a config's shadows'
    ``t_acq_s`` are this over :data:`~..units.NS_PER_S`)."""
    return int(round(cfg["bell"]["t_acq_s"] * NS_PER_S))


def period_windows(cfg: dict) -> int:
    """Windows per test period (0: continuous acquisition): ``link_emulator.test_period_s`` over
    the window length; ValueError naming the key when a period holds fewer than
    ``bell.n_runs`` windows. The rule of ``graph/schedule.py`` ``WindowSchedule.from_config``
    and of loading alike."""
    bell, period = cfg["bell"], cfg["link_emulator"]["test_period_s"]
    if period <= 0:
        return 0
    windows = int(round(period * NS_PER_S / acquisition_ns(cfg)))
    if windows < bell["n_runs"]:
        raise ValueError(f"link_emulator.test_period_s: {period:g} s is shorter than "
                         f"bell.n_runs * bell.t_acq_s = {bell['n_runs'] * bell['t_acq_s']:g} s")
    return windows


def _schedule(cfg: dict, path: str) -> None:
    try:
        period_windows(cfg)
    except ValueError as e:
        raise ConfigError(f"{path}: {e}") from None


def _grid(cfg: dict, path: str) -> None:
    step, kind = cfg["shadow"]["grid_step_deg"], cfg["shadow"]["grid_kind"]
    cells = grid_cells(step, kind)
    if cells is None:
        raise ConfigError(f"{path}: shadow.grid_step_deg: {step:g}: 180 / grid_step_deg must "
                          "be a whole number (e.g. 0.25, 0.5, 1, 2)")
    if cells > MAX_GRID_CELLS:
        raise ConfigError(f"{path}: shadow.grid_step_deg: {step:g} deg makes a {kind} grid of "
                          f"{cells} cells, more than {MAX_GRID_CELLS}: take a coarser step")


def _recorder(cfg: dict, path: str) -> None:
    target = cfg["recorder"]["rrd_path"]
    if target and os.path.isdir(target):
        raise ConfigError(f"{path}: recorder.rrd_path: {echo(target)} is a directory: give "
                          "the path of a file")


def check_recording(cfg: dict, path: str | None = None) -> None:
    """Refuse to start a recording that would overwrite one: ``recorder.bag_path`` (when set)
    must not exist (ConfigError naming ``path``, default the config's, and the key)."""
    bag = cfg["recorder"]["bag_path"]
    if bag and os.path.lexists(bag):
        kind = "a directory" if os.path.isdir(bag) else "a file"
        raise ConfigError(f"{path or cfg.get('_path', 'config')}: recorder.bag_path: "
                          f"{echo(bag)} exists already ({kind}): a bag is written anew, never "
                          "appended to; remove it or name a new one")


def check_references(cfg: dict, path: str) -> None:
    """Refuse a validated configuration whose keys disagree (ConfigError naming file and key)."""
    for check in (_time, _launch, _stations, _satellites, _schedule, _grid, _recorder):
        check(cfg, path)
