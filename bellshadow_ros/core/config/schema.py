"""The configuration schema: every key's type, default, unit and range, declared once.

``name: Type(min, max) = Key(default, description)``; ``Key(..., ...)`` is a required key. A
key's unit is in its name (``_s``, ``_m``, ``_deg``, ``_hz``) and, in brackets, at the end of
its description. Choices that exist elsewhere in the core are imported from there.
:class:`Config` is the whole file; ``bellshadow config --defaults`` and ``--json-schema`` print
it (:mod:`.emit`).
"""

import re
from typing import Annotated, Optional

from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    PlainSerializer,
    SerializationInfo,
    create_model,
)
from pydantic_core import PydanticCustomError

from ..earth.grid import GRID_KINDS
from ..earth.orbits import ID_PREFIX_PATTERN, OrbitError, check_id_prefix
from ..earth.stations import STATION_REQUIRED, Station
from ..earth.time import TimeError, check_ros_time, utc_to_unix_ns
from ..fields import Choice, Flag, Key, NodeName, Number, PathText, Section, Text, Whole, echo
from ..physics import scenarios as sc
from ..physics.channel import HardwareKeys
from ..physics.rates import ACCIDENTAL_MODELS
from ..shard import Shard

#: The graph's nodes, by name (``bellshadow_ros.launcher.NODES``: module ``<name>_node``).
NODE_NAMES = ("ephemeris", "link_emulator", "coincidence", "bell_test", "shadow",
              "rerun_recorder", "markers")
#: Where the rerun_recorder node sends its recording (``viz/sinks.py`` implements them).
RECORDER_MODES = ("auto", "spawn", "connect", "serve", "save")
#: Synthetic constellation patterns (``core/earth/orbits.py``: polar_ring, walker).
SYNTHETIC_KINDS = ("polar_ring", "walker_delta", "walker_star")
#: ``station_defaults``: every station key but the required ones, same types and defaults.
StationDefaults = create_model(
    "StationDefaults", __base__=Section,
    __doc__="Values of the station keys a ground station leaves out.",
    **{name: (f.annotation, f) for name, f in Station.model_fields.items()
       if name not in STATION_REQUIRED})


def _utc(value: str) -> str:
    try:
        utc_to_unix_ns(value, "")
    except TimeError as e:
        raise PydanticCustomError("utc_time", "{reason}", {"reason": e.reason}) from None
    return value


def _ros_utc(value: str) -> str:
    try:
        check_ros_time(utc_to_unix_ns(value, ""), "")
    except TimeError as e:
        raise PydanticCustomError("utc_time", "{reason}", {"reason": e.reason}) from None
    return value


def _id_prefix(value: str) -> str:
    try:
        return check_id_prefix(value)
    except OrbitError as e:
        raise PydanticCustomError("id_prefix", "{reason}",
                                  {"reason": str(e).split(": ", 1)[1]}) from None


def _shard(value: str) -> Shard:
    try:
        return Shard.parse(value, "")
    except ValueError as e:
        raise PydanticCustomError("shard", "{reason}",
                                  {"reason": str(e).split(": ", 1)[1]}) from None


def _shard_in(value):
    return str(value) if isinstance(value, Shard) else value


def _shard_out(value, info: SerializationInfo):
    return str(value) if info.mode_is_json() else value


#: A memory size as rerun reads it (``re_memory::MemoryLimit``): a number and one of these
#: units (case as written), or a percentage of the machine's RAM ("25%").
MEMORY_UNITS = {"B": 1, "kB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12,
                "KiB": 2**10, "MiB": 2**20, "GiB": 2**30, "TiB": 2**40}
#: The range of ``recorder.server_memory_limit``, bytes (and percent of the RAM).
SERVER_MEMORY_MIN_BYTES, SERVER_MEMORY_MAX_BYTES = 2**20, 2**40
SERVER_MEMORY_MIN_PERCENT, SERVER_MEMORY_MAX_PERCENT = 1.0, 100.0
MEMORY_SIZE_PATTERN = (r"^\s*[0-9]+(\.[0-9]*)?([eE][+-]?[0-9]+)?\s*"
                       r"(B|kB|MB|GB|TB|KiB|MiB|GiB|TiB|%)\s*$")
_MEMORY_SIZE = re.compile(r"^\s*([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)\s*"
                          r"([A-Za-z%]*)\s*$")


def memory_size_bytes(value: str) -> tuple[float, str]:
    """``(amount, unit)`` of a memory size: bytes, or a percentage with unit ``"%"``;
    ValueError saying what is wrong with it (its range is not checked)."""
    units = f"{', '.join(MEMORY_UNITS)} (as written) or %"
    m = _MEMORY_SIZE.match(value)
    if m is None:
        raise ValueError(f"is not a memory size: a number and a unit, {units}")
    number, unit = float(m.group(1)), m.group(2)
    if not unit:
        raise ValueError(f"has no unit: give one of {units}")
    if unit == "%":
        return number, unit
    if unit not in MEMORY_UNITS:
        raise ValueError(f"has the unit {echo(unit, 20)}: give one of {units}")
    return number * MEMORY_UNITS[unit], unit


def _memory_size(value: str) -> str:
    try:
        amount, unit = memory_size_bytes(value)
    except ValueError as e:
        raise PydanticCustomError("memory_size", "{got} {reason}, e.g. 64MiB, 1GiB, 10%",
                                  {"got": echo(value, 60), "reason": str(e)}) from None
    if unit == "%":
        lo, hi = SERVER_MEMORY_MIN_PERCENT, SERVER_MEMORY_MAX_PERCENT
        shown = (f"{lo:g}%", f"{hi:g}%")
    else:
        lo, hi = SERVER_MEMORY_MIN_BYTES, SERVER_MEMORY_MAX_BYTES
        shown = ("1MiB", "1TiB")
    if not amount >= lo:   # NaN too
        raise PydanticCustomError("memory_size", "{got} is below the minimum {lo}",
                                  {"got": echo(value, 60), "lo": shown[0]})
    if not amount <= hi:
        raise PydanticCustomError("memory_size", "{got} is above the maximum {hi}",
                                  {"got": echo(value, 60), "hi": shown[1]})
    return "".join(value.split())     # rerun reads it as written, without spaces


#: The shortest ``recorder.rrd_part_s`` but 0, s: each part is a file, closed and compacted.
MIN_RRD_PART_S = 10.0


def _rrd_part(value: float) -> float:
    if 0.0 < value < MIN_RRD_PART_S:
        raise PydanticCustomError("rrd_part", "{got} is below the minimum {lo} (0: one file)",
                                  {"got": f"{value:g}", "lo": f"{MIN_RRD_PART_S:g}"})
    return value


#: An ISO 8601 UTC instant; :data:`SimUtc`: one ROS time can carry (1970 .. 2038-01-19).
Utc = Annotated[Text, AfterValidator(_utc)]
SimUtc = Annotated[Text, AfterValidator(_ros_utc)]
#: A synthetic pattern's satellite id prefix (``earth/orbits.py``: ID_PREFIX_PATTERN).
IdPrefix = Annotated[Text, AfterValidator(_id_prefix)]
#: ``k/N``: shard k of N, parsed once, at load: a :class:`~..shard.Shard` (its text in JSON).
ShardSpec = Annotated[Text, AfterValidator(_shard), BeforeValidator(_shard_in),
                      PlainSerializer(_shard_out)]
#: A memory size rerun reads (:data:`MEMORY_UNITS`), 1MiB .. 1TiB or 1% .. 100% of the RAM.
MemorySize = Annotated[Text, AfterValidator(_memory_size)]
#: Wall seconds per .rrd part: 0 (one file) or :data:`MIN_RRD_PART_S` .. 1e7.
RrdPartSeconds = Annotated[Number(0.0, 1e7), AfterValidator(_rrd_part)]


class Synthetic(Section):
    """A synthetic pattern of circular orbits, turned into SGP4 element sets."""

    kind: Choice(SYNTHETIC_KINDS) = Key(..., "pattern: polar_ring of N at altitude h; "
                                             "walker_delta and walker_star i: T/P/F",
                                        examples=["polar_ring"])
    n_satellites: Whole(1, 10000) = Key(1, "polar_ring only")
    total: Optional[Whole(1, 100000)] = Key(None, "walker: T")
    planes: Optional[Whole(1, 1000)] = Key(None, "walker: P")
    phasing: Whole(0, 1000) = Key(0, "walker: F")
    altitude_m: Number(100e3, 50000e3) = Key(500e3, "circular orbit altitude [m]")
    inclination_deg: Number(0.0, 180.0) = Key(90.0, "orbit inclination [deg]")
    raan_deg: Number(-360.0, 360.0) = Key(0.0, "right ascension of the ascending node "
                                               "(walker: of plane 0) [deg]")
    phase_deg: Number(-360.0, 360.0) = Key(0.0, "mean anomaly of the first satellite at the "
                                                "epoch [deg]")
    epoch_utc: Optional[Utc] = Key(None, "element-set epoch; default: time.start_utc "
                                          "[UTC, ISO 8601]")
    id_prefix: Optional[IdPrefix] = Key(None, "satellite ids <prefix>_NN...; default: ring or "
                                              "walker, then ring<i>, walker<i>",
                                        json_schema_extra={"pattern": ID_PREFIX_PATTERN})


class Time(Section):
    """Simulated time: the ephemeris node publishes it on /clock."""

    start_utc: SimUtc = Key("2026-06-21T00:00:00Z", "sim time at start [UTC, ISO 8601]")
    time_scale: Number(1e-3, 1e5) = Key(1.0, "sim seconds per wall second")
    duration_s: Number(0.0, 1e9) = Key(0.0, "sim seconds to run; 0: unbounded [s]")
    clock_rate_hz: Number(1.0, 1000.0) = Key(50.0, "/clock publications per wall second [Hz]")
    start_wait_s: Number(0.0, 600.0) = Key(60.0, "wall seconds sim time may wait at start for "
                                                 "the other nodes of launch.nodes and the "
                                                 "readers of the link geometry (2 s at most "
                                                 "when launch.nodes names no other); 0: starts "
                                                 "at once [s]")


class Constellation(Section):
    """The satellites: TLE files first, then synthetic patterns."""

    tle_files: list[PathText] = Key([], "TLE files (several satellites each), relative to the "
                                        "config file")
    synthetic: list[Synthetic] = Key([], "synthetic patterns, in order")
    ids: list[Text] = Key([], "keep only these satellite ids (empty: all)")


class Hardware(HardwareKeys):
    """Satellite and source hardware, and the atmosphere (paper Table I)."""


class Links(Section):
    """Which links the ephemeris node publishes."""

    space_links: Flag = Key(False, "also publish satellite-satellite links; the "
                                   "constellation shadow joins satellites only over them "
                                   "(false: a cell connects only through the reference's own "
                                   "satellite)")
    atmosphere_margin_m: Number(0.0, 1000e3) = Key(100e3, "a space link is visible when its "
                                                          "line of sight clears the Earth plus "
                                                          "this [m]")


class Background(Section):
    """Sky background at the ground ends: constant, or following the Sun (docs/physics.md
    §3.2): with model sun, each station's (and the shadow grid's) background_rate_hz is its
    night rate."""

    model: Choice(sc.BACKGROUND_MODELS) = Key(
        sc.CONSTANT_BACKGROUND,
        "constant: every ground end's background_rate_hz at all times; sun: "
        "that rate with the Sun below -18 deg, day_rate_hz with it above "
        "the horizon, log-linear in between (Skyfield's Sun at each station "
        "and grid cell, at each instant)")
    day_rate_hz: Number(0.0, 1e9) = Key(1e5, "background by day, with model sun [Hz]")


class Ephemeris(Section):
    """The ephemeris node."""

    rate_hz: Number(1e-3, 100.0) = Key(1.0, "publications per sim second [Hz]")
    skip_when_behind: Flag = Key(False, "for benchmarks only: when the node cannot keep up, "
                                        "skip geometry samples (counted, skipped_publications; "
                                        "the link nodes do not emulate the windows in the "
                                        "gaps) and keep sim time at time_scale; false: every "
                                        "sample is published, in order, and sim time runs "
                                        "slower than time_scale instead")
    geometry_rows: Choice(("visible", "all")) = Key(
        "visible", "the links a links/geometry sample holds as rows: visible, only those "
                   "usable at that instant (a link of the satellites covered that is not a "
                   "row is not visible); all, every link, visible or not")


class Launch(Section):
    """The launcher: bellshadow launch."""

    class RestartOverrides(Section):
        """Restart policy of single nodes; a node left out (or null) follows launch.restart."""

        ephemeris: Optional[Choice(("on-failure", "never", "always"))] = Key(
            None, "the clock owner: restarted, it resumes sim time where it stopped")
        link_emulator: Optional[Choice(("on-failure", "never", "always"))] = Key(
            None, "null: launch.restart")
        coincidence: Optional[Choice(("on-failure", "never", "always"))] = Key(
            None, "null: launch.restart")
        bell_test: Optional[Choice(("on-failure", "never", "always"))] = Key(
            None, "null: launch.restart")
        shadow: Optional[Choice(("on-failure", "never", "always"))] = Key(
            None, "null: launch.restart")
        rerun_recorder: Optional[Choice(("on-failure", "never", "always"))] = Key(
            None, "restarted, it records to a new file: <rrd_path stem>.1.rrd, then .2.rrd")
        markers: Optional[Choice(("on-failure", "never", "always"))] = Key(
            None, "null: launch.restart")

    nodes: list[Choice(NODE_NAMES)] = Key(["ephemeris", "markers"],
                                          "nodes the launcher starts, in order (at least one, "
                                          "each once)")
    restart: Choice(("on-failure", "never", "always")) = Key(
        "on-failure", "when a node exits, restart it (on-failure: after a non-zero exit code "
                      "or a signal; always: after any exit) or stop the graph (never); the "
                      "clock owner's exit 0 (its sim duration reached) and exit code 2 "
                      "(configuration refused) always stop it; restarts wait 0.5 s, doubling "
                      "up to 8 s, and a node's 6th exit within 60 s stops the graph; "
                      "bellshadow launch --restart overrides it for every node")
    restart_overrides: RestartOverrides = Field(
        default_factory=RestartOverrides, description="restart policy per node, e.g. "
                                                      "{rerun_recorder: never}")


class Sources(Section):
    """The nodes whose messages the graph uses (names relative to the graph's namespace, or
    fully qualified): a stream from any other node is refused."""

    ephemeris: NodeName = Key("ephemeris", "publishes /links/geometry and /ground_stations")
    link_emulator: NodeName = Key("link_emulator", "publishes the emulated clicks and the "
                                                   "count-level counts")
    coincidence: NodeName = Key("coincidence", "publishes the click-level counts")


class Bell(Section):
    """Bell tests (docs/physics.md §4); used by link_emulator, coincidence, bell_test, shadow."""

    t_acq_s: Number(1e-6, 10.0) = Key(1e-3, "acquisition window of one run [s]")
    n_runs: Whole(2, 100000) = Key(30, "runs per test")
    n_sigma: Number(0.0, 100.0) = Key(1.0, "verdict: S_mean - n sigma >= 2")
    coincidence_window_s: Number(1e-12, 1e-3) = Key(1e-9, "tau_c [s]")
    accidental_model: Choice(ACCIDENTAL_MODELS) = Key("physical", "accidental coincidences "
                                                                  "(docs/physics.md)")
    key_settings: Flag = Key(True, "QKD: key settings {0, 45} deg at both ends")
    publish_stride_runs: Whole(0, 100000) = Key(0, "bell_test: publish a test every this many "
                                                   "runs; 0: n_runs")
    max_clicks_per_window: Whole(1, 1_000_000_000) = Key(10_000_000, "clicks or counts per "
                                                                      "window above this are "
                                                                      "refused")


class LinkEmulator(Section):
    """The link_emulator node (the live link graph)."""

    satellite_ids: list[Text] = Key([], "this emulator's share; empty: all")
    click_links: list[Text] = Key([], "link ids simulated at click level")
    scenario: Choice(sc.LINK_SCENARIOS) = Key(sc.SINGLE_DOWNLINK,
                                              "scenario of the satellite-station links")
    double_downlink_pairs: list[Text] = Key([], "station pairs 'a:b' for double downlinks")
    swap_probability: Number(0.0, 1.0) = Key(0.9, "p_sw: success probability of one "
                                                  "entanglement swap")
    swap_pairs: list[Text] = Key([], "station pairs 'a:b' for swapped downlinks")
    uplink_stations: list[Text] = Key([], "stations whose single links are uplinks")
    test_period_s: Number(0.0, 1e6) = Key(1.0, "sim s between Bell tests (n_runs windows each); "
                                               "0: every window [s]")
    max_windows_per_tick: Whole(1, 10_000_000) = Key(2000, "windows emulated per processing "
                                                           "step before yielding")
    click_batch_windows: Whole(1, 10_000) = Key(1, "click-mode windows per message: N > 1 "
                                                    "packs N consecutive windows' clicks and "
                                                    "tables in one DetectorClicksBatch / "
                                                    "CoincidenceCountsBatch; 1: one message a "
                                                    "window")
    data_plane: Choice(sc.DATA_PLANES) = Key(sc.BATCHED, "count-mode windows and tests: batched "
                                                    "(one topic per shard: batches/counts, "
                                                    "batches/bell, many links a message) or "
                                                    "per_link, the older contract kept for "
                                                    "compatibility (links/<id>/counts, .../bell)")


class Shadow(Section):
    """The shadow node (Bell shadows on a whole-Earth grid)."""

    grid_step_deg: Number(0.05, 10.0) = Key(1.0, "grid cell size [deg]")
    grid_kind: Choice(GRID_KINDS) = Key("latlon", "whole-Earth grid")
    period_s: Number(0.01, 1e6) = Key(10.0, "sim seconds between shadows [s]")
    scenarios: list[Choice(sc.SHADOW_SCENARIOS)] = Key([sc.SINGLE_DOWNLINK], "shadows computed")
    reference_station: Text = Key(sc.SUBSATELLITE, "double downlink / swap reference: a station "
                                                f"id or {sc.SUBSATELLITE}")
    swap_probability: Number(0.0, 1.0) = Key(0.9, "p_sw: success probability of one "
                                                  "entanglement swap")
    qber_max: Number(0.0, 0.5) = Key(0.11, "QBER shadow: QBER below this")
    qber_min_key_coincidences: Whole(1, 2**31) = Key(1, "QBER shadow: key-basis coincidences "
                                                        "it needs")
    qcs_n_min: Number(1.0, 1e9) = Key(30.0, "QCS: minimum mean pairs N_min")
    qcs_target_s: Number(1e-15, 1.0) = Key(1e-9, "QCS: precision target t_bin [s]")
    max_elements: Whole(1024, 2**31) = Key(4194304, "table entries per chunk")
    skip_below_probability: Number(0.0, 1e-3) = Key(1e-12, "cells that provably pass with less "
                                                           "are not sampled")
    pairs_per_task: Whole(64, 2**31) = Key(4096, "(satellite, cell) pairs per task, each with "
                                                 "its own generator")
    workers: Whole(1, 256) = Key(1, "processes a snapshot's tasks run in (same shadows for any "
                                    "number)")
    engine: Choice(sc.ENGINES) = Key(sc.MONTE_CARLO,
                                     "monte_carlo: draw and test every cell's tables; "
                                     "tabulated: draw each cell's verdict from its exact pass "
                                     "probability (same law, no S per cell, expected shadow "
                                     "area); asymptotic: the verdict of the expected counts "
                                     "(quick scans, no finite-statistics law)")
    constellation_reading: Choice(sc.CONSTELLATION_READINGS) = Key(
        sc.SWAP_TEST, "constellation shadow: connectivity: a cell passes when it and the "
                   "reference each pass a single-downlink test with satellites joined by "
                   "space links (the paper's figure); swap_test: a connected cell must also "
                   "pass the end-to-end swap test with p_sw^(hops + 1)")


class Recorder(Section):
    """The rerun_recorder node (live shadows in Rerun)."""

    mode: Choice(RECORDER_MODES) = Key("auto", "auto: spawn a viewer with a display, else "
                                               "save + serve")
    rrd_path: Text = Key("out/bellshadow.rrd", ".rrd file (save)")
    connect_url: Text = Key("rerun+http://127.0.0.1:9876/proxy", "viewer gRPC URL (connect)")
    grpc_port: Whole(1, 65535) = Key(9876, "gRPC port on 127.0.0.1 (serve) or of the spawned "
                                           "viewer (spawn)")
    web_port: Whole(1, 65535) = Key(9090, "web viewer HTTP port on 127.0.0.1 (serve)")
    bag_path: Optional[Text] = Key(None, "also record the graph to this rosbag2 bag (a "
                                         "directory that must not exist: MCAP storage and "
                                         "metadata.yaml, sim time as log time); a restarted "
                                         "recorder writes <bag_path>.1, .2, ...")
    max_plotted_links: Whole(0, 10**6) = Key(64, "links whose S, QBER and rate are plotted "
                                                 "(the first with tests); the others' tests "
                                                 "are counted, summarised and bagged")
    track_s: Number(0.0, 1e6) = Key(5700.0, "sim seconds of past orbit track [s]")
    track_step_s: Number(0.1, 1e5) = Key(30.0, "sim seconds between kept orbit-track points [s]")
    server_memory_limit: MemorySize = Key(
        "64MiB", "memory the gRPC server (serve) keeps for late viewers; older data is "
                 "dropped from it, never from the .rrd: a number and a unit (B, kB, MB, GB, "
                 "TB, KiB, MiB, GiB, TiB), 1MiB .. 1TiB, or a share of the RAM, 1% .. 100% "
                 "[bytes, e.g. 64MiB, 1GiB]",
        json_schema_extra={"pattern": MEMORY_SIZE_PATTERN})
    rrd_part_s: RrdPartSeconds = Key(
        120.0, "wall seconds per .rrd part: then the recording goes on in <stem>.part2.rrd, "
               "<stem>.part3.rrd, ... (rerun keeps an index entry per chunk in memory until a "
               "file is closed; parts bound it); the viewer opens all parts as one recording; "
               f"0: one file, else at least {MIN_RRD_PART_S:g} [s]")
    optimize_rrd: Flag = Key(True, "when a .rrd (part) is closed, compact its chunks "
                                   "(rerun rrd optimize: the same rows in a few large chunks, "
                                   "a quarter of the size); kept as written if that fails")


def _section(model):
    return Field(default_factory=model, description=model.__doc__)


class Config(Section):
    """A bellshadow project configuration (one YAML file per scenario)."""

    seed: Whole(0, 2**63 - 1) = Key(20261212, "seeds every random generator")
    shard: ShardSpec = Key("1/1", "this process's share of the satellites, k/N: shard k of N "
                                  "owns the satellites at positions k-1, k-1+N, ... of the "
                                  "constellation and their links (link_emulator, coincidence, "
                                  "bell_test and shadow; bellshadow launch --shard)",
                           examples=["1/2"], validate_default=True)
    time: Time = _section(Time)
    constellation: Constellation = _section(Constellation)
    hardware: Hardware = _section(Hardware)
    links: Links = _section(Links)
    background: Background = _section(Background)
    ephemeris: Ephemeris = _section(Ephemeris)
    station_defaults: StationDefaults = _section(StationDefaults)
    ground_stations: list[Station] = Key([], "stations, or load them from ground_stations_file")
    ground_stations_file: Optional[PathText] = Key(None, "a YAML file with a ground_stations "
                                                         "list, read before the inline ones; "
                                                         "relative to the config file")
    launch: Launch = _section(Launch)
    sources: Sources = _section(Sources)
    bell: Bell = _section(Bell)
    link_emulator: LinkEmulator = _section(LinkEmulator)
    shadow: Shadow = _section(Shadow)
    recorder: Recorder = _section(Recorder)
