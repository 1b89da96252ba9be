"""shadow: whole-Earth Bell shadows of every satellite, on a sim-time cadence and on demand.

Subscribes
  constellation/ephemeris   bellshadow_msgs/Ephemeris (the satellites' states)
  ground_stations           bellshadow_msgs/GroundStationArray, transient local (references)
Publishes
  shadows/<scenario>        bellshadow_msgs/BellShadow, one per satellite (one per instant for
                             the constellation shadow), for each of ``shadow.scenarios``, at the
                             first ephemeris at least ``period_s`` sim seconds after the last
  /diagnostics               diagnostic_msgs/DiagnosticArray, once a wall second
Serves
  shadows/compute           bellshadow_msgs/srv/ComputeShadow (scenario + overrides + instant)

The cadence follows the ephemeris stamps (sim time), so the node needs no /clock of its own.
Every shadow's generator is seeded from (config ``seed``, scenario, instant): the same
instant and parameters give the same shadow, on the topic and from the service.

Names are relative to the node's namespace (``bellshadow launch --namespace``).
Parameters: every key of the shadow, bell, hardware and sources sections and ``seed``;
applied while running: ``shadow.period_s``, ``shadow.reference_station``.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from bellshadow_msgs.msg import BellShadow, Ephemeris, GroundStationArray
from bellshadow_msgs.srv import ComputeShadow

from ..core import shadow as sh
from ..core.config import ConfigError, check_value
from ..core.config.limits import MAX_GRID_CELLS
from ..core.earth.grid import grid_cells, make_grid
from ..core.earth.stations import StationError, StationRegistry, station_from_dict
from ..core.graph.ephemeris import EphemerisModel
from ..core.graph.inputs import future_problem
from ..core.physics.scenarios import CONSTELLATION, REFERENCED, SHADOW_SCENARIOS, SUBSATELLITE
from . import common
from .common.convert import station_from_msg, time_ns
from .common.diagnostics import (
    OK,
    WARN,
    LogLimiter,
    clip,
    diagnostic_status,
    publish_diagnostics,
    staleness,
)
from .common.params import ConfigParameters, load_node_config
from .common.run import run
from .common.shadows import request_overrides, shadow_msg
from .common.sources import Sources


class ShadowNode(Node):

    def __init__(self):
        super().__init__("shadow")
        cfg = load_node_config(self, "constellation, hardware, bell, shadow")
        self.config = ConfigParameters(self, cfg, "shadow", check=self._check_parameter)
        cfg = self.cfg = self.config.cfg
        path = cfg["_path"]
        s = cfg["shadow"]
        self.scenarios = list(s["scenarios"])
        self.params = sh.ShadowParams.from_config(cfg)
        self.seed = int(cfg["seed"])
        try:
            self.grid = make_grid(s["grid_step_deg"], s["grid_kind"])
        except ValueError as e:
            raise ConfigError(f"{path}: shadow.grid_step_deg: {e}") from None
        self._own_grid = (self.grid.step_deg, self.grid.kind)
        self._grids = {self._own_grid: self.grid}
        self.model = EphemerisModel.from_config(cfg)
        self.known_satellites = set(self.model.constellation.ids)
        # this node's shard (core/shard.py): its satellites' shadows; the constellation's
        # shadow and the compute service on shard 1
        self.shard = cfg["shard"]
        self.owned = set(self.shard.satellites(self.model.constellation.ids))
        self.registry = StationRegistry(station_from_dict(d) for d in cfg["ground_stations"])
        self.latest = None          # (unix_ns, ids, pos, vel) of the newest ephemeris
        self._next_ns = None
        self._refusals = LogLimiter()
        self.counts = {"ephemerides": 0, "snapshots": 0, "shadows_published": 0,
                       "service_calls": 0, "service_refusals": 0, "skipped_referenced": 0,
                       "satellites_dropped": 0, "snapshot_errors": 0}
        self.last_wall_s = 0.0
        self._ephemeris_heard = time.monotonic()    # the last ephemeris (or the start), wall s
        self.last_problem = ""

        self.pubs = {x: self.create_publisher(BellShadow, common.topic_shadow(x), common.RELIABLE)
                     for x in self.scenarios}
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS,
                                              common.DIAGNOSTICS)
        # both from the ephemeris only (common.sources)
        self.sources = Sources(self, cfg["sources"])
        self.sources.subscribe(Ephemeris, common.TOPIC_EPHEMERIS, "ephemeris",
                               self._on_ephemeris, common.RELIABLE, self._refuse, "ephemerides")
        self.sources.subscribe(GroundStationArray, common.TOPIC_GROUND_STATIONS, "ephemeris",
                               self._on_stations, common.LATCHED, self._refuse, "stations")
        # on-demand shadows run in their own group (and executor thread): a long request never
        # holds up the ephemerides, the periodic shadows or the diagnostics
        if self.shard.index == 1:
            self.create_service(ComputeShadow, common.SERVICE_COMPUTE, self._on_compute,
                                qos_profile=common.SERVICE,
                                callback_group=MutuallyExclusiveCallbackGroup())
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.get_logger().info(
            f"shadows {self.scenarios} on a {self.grid.kind} {self.grid.step_deg:g} deg grid "
            f"({len(self.grid)} cells) every {s['period_s']:g} sim s"
            + ("" if self.shard.whole else
               f", shard {self.shard}: satellites {sorted(self.owned)}"))

    # ------------------------------------------------------------------ inputs
    def _check_parameter(self, name: str, value) -> str | None:
        """Why a live parameter value cannot be taken now (None: it can)."""
        if name == "shadow.reference_station" and value != SUBSATELLITE \
                and value not in self.registry:
            return f"unknown station {clip(str(value), 64)!r} (not configured or registered)"
        return None

    def _refuse(self, what: str, reason: str) -> None:
        key = f"{what}_refused"
        self.counts[key] = self.counts.get(key, 0) + 1
        self.last_problem = f"{what} refused: {clip(reason)}"
        line = self._refusals((what, reason[:80]), self.last_problem)
        if line is not None:
            self.get_logger().warning(line)

    def _on_stations(self, msg: GroundStationArray) -> None:
        reg = StationRegistry()
        for m in msg.stations:
            try:
                reg.join(station_from_msg(m))
            except StationError as e:
                self.last_problem = f"/ground_stations: station {m.id!r}: {e.field}: {e.reason}"
                self.get_logger().warning(self.last_problem)
        self.registry = reg

    def _on_ephemeris(self, msg: Ephemeris) -> None:
        self._ephemeris_heard = time.monotonic()
        ns = time_ns(msg.header.stamp)
        why = future_problem(ns, self.get_clock().now().nanoseconds, "ephemeris stamp")
        if why:
            self._refuse("ephemerides", why)
            return
        ids = [s.id for s in msg.satellites]
        pos = np.array([s.position_ecef_m for s in msg.satellites], float).reshape(-1, 3)
        vel = np.array([s.velocity_ecef_mps for s in msg.satellites], float).reshape(-1, 3)
        self.counts["ephemerides"] += 1
        ok = np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
        if not ok.all():
            bad = [i for i, k in zip(ids, ok) if not k]
            self.counts["satellites_dropped"] += len(bad)
            self.last_problem = clip(f"ephemeris at {ns} ns: non-finite state of {bad}; left out")
            self.get_logger().warning(self.last_problem)
        known = np.array([i in self.known_satellites for i in ids], bool)
        if not known.all():
            bad = [i for i, k in zip(ids, known) if not k]
            self.counts["satellites_dropped"] += len(bad)
            self.last_problem = clip(f"ephemeris at {ns} ns: {len(bad)} satellite(s) not in the "
                                     f"configured constellation left out: {bad}")
            self.get_logger().warning(self.last_problem)
            ok &= known
        if not ok.all():
            ids = [i for i, k in zip(ids, ok) if k]
            pos, vel = pos[ok], vel[ok]
        self.latest = (ns, ids, pos, vel)
        if not ids:
            return
        if self._next_ns is not None and ns < self._next_ns - int(
                self.config.cfg["shadow"]["period_s"] * 1e9):
            self._next_ns = None  # sim time jumped back (restart): start over
        if self._next_ns is None or ns >= self._next_ns:
            self._next_ns = ns + int(round(self.config.cfg["shadow"]["period_s"] * 1e9))
            self._snapshot(ns, ids, pos, vel)

    def _reference(self, ref_id: str):
        if ref_id == SUBSATELLITE:
            return SUBSATELLITE
        for st in self.registry:
            if st.id == ref_id:
                return st
        raise KeyError(ref_id)

    # ------------------------------------------------------------------ shadows
    def _compute(self, scenario, ns, ids, pos, vel, params, grid, ref):
        return sh.graph_shadows(self.seed, scenario, ids, pos, vel, ns, grid, params, ref)

    def _share(self, scenario, ids, pos, vel):
        """The satellites of ``scenario``'s snapshot this shard computes: its own (all of
        them for the constellation's shadow, on shard 1 only)."""
        if self.shard.whole:
            return ids, pos, vel
        if scenario == CONSTELLATION:
            return (ids, pos, vel) if self.shard.index == 1 else ([], pos[:0], vel[:0])
        keep = np.array([i in self.owned for i in ids], bool)
        return [i for i, k in zip(ids, keep) if k], pos[keep], vel[keep]

    def _snapshot(self, ns, ids, pos, vel) -> None:
        t0 = time.monotonic()
        ref_id = self.config.cfg["shadow"]["reference_station"]
        for scenario in self.scenarios:
            ref = SUBSATELLITE
            if scenario in REFERENCED:
                try:
                    ref = self._reference(ref_id)
                except KeyError:
                    self.counts["skipped_referenced"] += 1
                    self.last_problem = (f"{scenario}: reference station {ref_id!r} is not "
                                         "registered; shadow skipped")
                    self.get_logger().warning(self.last_problem)
                    continue
            mine = self._share(scenario, ids, pos, vel)
            if not mine[0]:
                continue
            try:
                shadows = self._compute(scenario, ns, *mine, self.params, self.grid, ref)
            except ValueError as e:  # bad input from the graph: say so, keep running
                self.counts["snapshot_errors"] += 1
                self.last_problem = f"{scenario} at {ns} ns: {e}"
                self.get_logger().error(self.last_problem)
                continue
            for s in shadows:
                self.pubs[scenario].publish(shadow_msg(s))
                self.counts["shadows_published"] += 1
        self.counts["snapshots"] += 1
        self.last_wall_s = time.monotonic() - t0

    def _on_compute(self, request, response):
        self.counts["service_calls"] += 1
        try:
            response.shadows = [shadow_msg(s) for s in self._serve(request)]
            response.success, response.reason = True, ""
        except (ValueError, KeyError) as e:
            response.success, response.reason = False, str(e).strip("'\"")
            response.shadows = []
            self.counts["service_refusals"] += 1
            self.last_problem = f"compute refused: {response.reason}"
            self.get_logger().warning(self.last_problem)
        return response

    def _serve(self, r):
        if r.scenario not in SHADOW_SCENARIOS:
            raise ValueError(f"scenario: {r.scenario!r} is not one of "
                             f"{', '.join(SHADOW_SCENARIOS)}")
        params = self.params.overridden(**request_overrides(r))
        grid = self.grid
        if r.grid_step_deg >= 0 and r.grid_step_deg != grid.step_deg:
            key = (float(r.grid_step_deg), grid.kind)
            if key not in self._grids:
                step = check_value("shadow.grid_step_deg", r.grid_step_deg)
                cells = grid_cells(step, grid.kind)
                if cells is not None and cells > MAX_GRID_CELLS:
                    raise ValueError(f"grid_step_deg: {step:g} deg makes a {grid.kind} grid of "
                                     f"{cells} cells, more than {MAX_GRID_CELLS}: ask for a "
                                     "coarser step")
                while len(self._grids) > 1:          # keep the node's own grid and one more
                    del self._grids[next(k for k in self._grids if k != self._own_grid)]
                try:
                    self._grids[key] = make_grid(step, grid.kind)
                except ValueError as e:
                    raise ValueError(f"grid_step_deg: {e}") from None
            grid = self._grids[key]
        ref_id = r.reference_id or self.config.cfg["shadow"]["reference_station"]
        ref = SUBSATELLITE
        if r.scenario in REFERENCED:
            try:
                ref = self._reference(ref_id)
            except KeyError:
                raise ValueError(f"reference_id: station {ref_id!r} is not registered") from None
        ns = time_ns(r.stamp)
        if ns == 0:
            if self.latest is None:
                raise ValueError("stamp: zero asks for the latest ephemeris, none received yet")
            ns, ids, pos, vel = self.latest
        else:
            state, _ = self.model.at_unix_ns(ns)
            ids, pos, vel = list(state.ids), state.position_ecef_m, state.velocity_ecef_mps
            if not state.ok.all():
                keep = np.asarray(state.ok, bool)
                ids = [i for i, k in zip(ids, keep) if k]
                pos, vel = pos[keep], vel[keep]
        if r.satellite_ids:
            unknown = [x for x in r.satellite_ids if x not in ids]
            if unknown:
                raise ValueError(f"satellite_ids: unknown {unknown} (known: {', '.join(ids)})")
            sel = [ids.index(x) for x in r.satellite_ids]
            ids, pos, vel = list(r.satellite_ids), pos[sel], vel[sel]
        return self._compute(r.scenario, ns, ids, pos, vel, params, grid, ref)

    def _publish_diagnostics(self) -> None:
        values = dict(self.counts, scenarios=",".join(self.scenarios),
                      grid_cells=len(self.grid), last_snapshot_wall_s=f"{self.last_wall_s:.3f}",
                      stations=len(self.registry), last_problem=self.last_problem,
                      ephemeris_age_s=f"{time.monotonic() - self._ephemeris_heard:.1f}")
        level = WARN if self.last_problem else OK
        message = self.last_problem or "ok"
        stale, why = staleness(self.resolve_topic_name(common.TOPIC_EPHEMERIS),
                               time.monotonic() - self._ephemeris_heard)
        if stale > level:
            level, message = stale, why
        publish_diagnostics(self, self.diag_pub, [
            diagnostic_status(self, "shadow", level, message, values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return run(ShadowNode, args, executor="multi")


if __name__ == "__main__":
    raise SystemExit(main())
