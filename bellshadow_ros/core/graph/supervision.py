"""What the launcher decides about its nodes, without processes: when a node exits, its
restart policy's verdict (:func:`decide`) and the delay before a restart (:class:`Backoff`);
what a restarted node starts from (:func:`recording_path`, :func:`resume_config`); and the
record of one process (:class:`NodeRun`), which the recordings report reads.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass, field

from ..earth.time import utc_to_unix_ns
from ..shard import Shard
from .clock import CLOCK_STARTED_MARK

#: The node that owns sim time: its exit with 0 (its sim duration reached) ends the graph.
CLOCK_OWNER = "ephemeris"
#: Restart policies (the schema's ``launch.restart`` choices).
RESTART_POLICIES = ("on-failure", "never", "always")
DEFAULT_RESTART = "on-failure"
#: Exit code of a node whose configuration was refused at start-up (nodes/common/run.py).
EXIT_CONFIG_REFUSED = 2


def how_it_ended(returncode: int) -> str:
    """``exit code 1``, or ``signal 9`` for Popen's -9."""
    return f"exit code {returncode}" if returncode >= 0 else f"signal {-returncode}"


def decide(policy: str, name: str, returncode: int) -> str:
    """What to do when node ``name`` exited with ``returncode`` under ``policy``: ``finished``
    (the clock owner ended its sim duration: the graph ends with code 0), ``restart``, or
    ``stop`` (the graph stops with a non-zero code)."""
    if policy not in RESTART_POLICIES:
        raise ValueError(f"restart policy {policy!r} is not one of {', '.join(RESTART_POLICIES)}")
    if name == CLOCK_OWNER and returncode == 0:
        return "finished"
    if returncode == EXIT_CONFIG_REFUSED or policy == "never":
        return "stop"
    if policy == "on-failure" and returncode == 0:
        return "stop"
    return "restart"


@dataclass
class Backoff:
    """Delays between the restarts of one node: ``first_s``, doubling up to ``max_s``, counted
    over the restarts of the last ``window_s`` (a node that has run quietly that long starts
    again at ``first_s``); once ``limit`` restarts fall within ``window_s``, :meth:`next_delay`
    gives None: the launcher gives up and stops the graph. Times are monotonic seconds."""

    first_s: float = 0.5
    max_s: float = 8.0
    limit: int = 5
    window_s: float = 60.0
    restarts: list = field(default_factory=list)

    def recent(self, now: float) -> int:
        """Restarts within the last ``window_s``."""
        return sum(1 for t in self.restarts if now - t < self.window_s)

    def next_delay(self, now: float) -> float | None:
        """The delay before the next restart, or None when the limit is reached."""
        n = self.recent(now)
        if n >= self.limit:
            return None
        return min(self.max_s, self.first_s * 2.0 ** n)

    def restart(self, now: float) -> float | None:
        """:meth:`next_delay`, and count the restart when there is one."""
        delay = self.next_delay(now)
        if delay is not None:
            self.restarts.append(now)
        return delay


def restart_policies(cfg: dict, names: list[str], override: str | None = None) -> dict:
    """The restart policy of every node in ``names``: ``override`` (``--restart``) for all, else
    ``launch.restart_overrides`` and ``launch.restart`` of ``cfg``."""
    if override is not None:
        if override not in RESTART_POLICIES:
            raise ValueError(f"--restart: {override!r} is not one of "
                             f"{', '.join(RESTART_POLICIES)}")
        return {n: override for n in names}
    launch_cfg = cfg.get("launch", {})
    default = launch_cfg.get("restart") or DEFAULT_RESTART
    per_node = launch_cfg.get("restart_overrides") or {}
    return {n: per_node.get(n) or default for n in names}


def recording_path(base: str, restarts: int) -> str:
    """The .rrd of the recorder after ``restarts`` restarts, absolute: ``base`` first, then
    ``<stem>.1.rrd``, ``<stem>.2.rrd`` ... (a restarted recorder never overwrites a
    recording)."""
    base = os.path.abspath(base)
    if restarts == 0:
        return base
    stem, ext = os.path.splitext(base)
    return f"{stem}.{restarts}{ext or '.rrd'}"


def _without_private(node):
    if isinstance(node, dict):
        return {k: _without_private(v) for k, v in node.items() if not str(k).startswith("_")}
    if isinstance(node, list):
        return [_without_private(v) for v in node]
    return str(node) if isinstance(node, Shard) else node   # a typed value: its YAML text


def resume_config(cfg: dict, offset_s: int) -> dict:
    """The configuration of a clock owner restarted ``offset_s`` whole sim seconds after
    ``time.start_utc``, from ``cfg`` as :func:`load_config` returns it: sim time starts there,
    every synthetic pattern keeps the original start as its element-set epoch (the same orbits),
    ``time.duration_s`` is what was left of it (at least 1 ms; 0 stays unbounded), and the
    stations are inline (paths are absolute already). A YAML mapping, for a file."""
    out = _without_private(cfg)
    start_ns = utc_to_unix_ns(cfg["time"]["start_utc"], "time.start_utc")
    resumed = time.gmtime(start_ns // 1_000_000_000 + int(offset_s))
    out["time"]["start_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", resumed)
    duration = cfg["time"]["duration_s"]
    if duration > 0:
        out["time"]["duration_s"] = max(duration - offset_s, 1e-3)
    for spec in out["constellation"]["synthetic"]:
        if not spec.get("epoch_utc"):
            spec["epoch_utc"] = cfg["time"]["start_utc"]
    out["ground_stations_file"] = None
    return out


_LOG_STAMP = re.compile(r"\[(?:DEBUG|INFO|WARN|ERROR|FATAL)\] \[(\d+\.\d+)\]")
_CLOCK_STARTED = re.compile(re.escape(CLOCK_STARTED_MARK) + r"(\d+(?:\.\d+)?) s")


def _mono_of(unix_s: float, now_mono: float, now_wall: float) -> float:
    """The monotonic time of Unix time ``unix_s`` (at most ``now_mono``)."""
    return now_mono - max(now_wall - unix_s, 0.0)


def logged_at(line: str, now_mono: float, now_wall: float) -> float:
    """The monotonic time (s) at which a node logged ``line``: from the wall stamp of its ROS
    log line (``[INFO] [1798084221.721561644] [name]: ...``), so the delay of the pipe and of
    the launcher's reader thread (seconds on a loaded machine) is not counted; ``now_mono``
    when the line has no stamp, or one in the future."""
    m = _LOG_STAMP.search(line)
    return now_mono if m is None else _mono_of(float(m.group(1)), now_mono, now_wall)


def clock_started_at(line: str, now_mono: float, now_wall: float) -> float:
    """The monotonic time (s) at which the clock owner's sim clock started, from the Unix time
    its start line gives (``CLOCK_STARTED_MARK``); from the line's log stamp (:func:`logged_at`)
    when it gives none. Creating its timers and services between the two can take a loaded
    process longer than a geometry step."""
    m = _CLOCK_STARTED.search(line)
    if m is None:
        return logged_at(line, now_mono, now_wall)
    return _mono_of(float(m.group(1)), now_mono, now_wall)


@dataclass
class NodeRun:
    """One process of one node: ``attempt`` 1 is the first start. ``returncode`` is None while
    it runs; ``recording`` is the .rrd of a rerun_recorder run, ``bag`` its bag (absolute;
    ``recorder.bag_path``)."""

    name: str
    attempt: int
    pid: int
    started: float
    params: dict
    recording: str | None = None
    bag: str | None = None                 # the rosbag2 bag of a rerun_recorder run
    returncode: int | None = None
    ended: float | None = None
    output_closed_at: float | None = None   # monotonic s: its output closed (it had exited)
    run_ended: str | None = None            # its line saying it ended with the run
    clock_started_at: float | None = None   # monotonic s: the clock owner's sim clock started
