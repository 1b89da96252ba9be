"""shadow: whole-Earth Bell shadows of every satellite, on a sim-time cadence and on demand.

Subscribes
  /constellation/ephemeris   bellshadow_msgs/Ephemeris (the satellites' states)
  /ground_stations           bellshadow_msgs/GroundStationArray, transient local (references)
Publishes
  /shadows/<scenario>        bellshadow_msgs/BellShadow, one per satellite (one per instant for
                             the constellation shadow), for each of ``shadow.scenarios``, at the
                             first ephemeris at least ``period_s`` sim seconds after the last
  /diagnostics               diagnostic_msgs/DiagnosticArray, once a wall second
Serves
  /shadows/compute           bellshadow_msgs/srv/ComputeShadow (scenario + overrides + instant)

The cadence follows the ephemeris stamps (sim time), so the node needs no /clock of its own.
Every shadow's generator is seeded from (config ``seed``, scenario, instant): the same
instant and parameters give the same shadow, on the topic and from the service.
"""

from __future__ import annotations

import time
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import (IntegerRange, ParameterDescriptor, ParameterType,
                                 SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from bellshadow_msgs.msg import BellShadow, Ephemeris, GroundStationArray
from bellshadow_msgs.srv import ComputeShadow

from ..core import shadows as sh
from ..core.config import ConfigError
from ..core.ephemeris import EphemerisModel
from ..core.grid import GRID_KINDS, make_grid
from ..core.stations import StationError, StationRegistry, station_from_dict
from . import common
from .convert import EARTH_FRAME, station_from_msg, time_msg, time_ns

SERVICE_COMPUTE = "/shadows/compute"


def shadow_topic(scenario: str) -> str:
    return f"/shadows/{scenario}"


def shadow_msg(s: sh.Shadow) -> BellShadow:
    """BellShadow message of a core :class:`~bellshadow_ros.core.shadows.Shadow`."""
    p = s.params
    msg = BellShadow()
    msg.header.stamp = time_msg(s.unix_ns)
    msg.header.frame_id = EARTH_FRAME
    msg.scenario = s.scenario
    msg.satellite_ids = list(s.satellite_ids)
    if s.reference is not None:
        msg.reference_id = s.reference[0]
        msg.reference_latitude_deg, msg.reference_longitude_deg = s.reference[1], s.reference[2]
    else:
        msg.reference_latitude_deg = msg.reference_longitude_deg = float("nan")
    msg.grid_kind = s.grid.kind
    msg.grid_step_deg = float(s.grid.step_deg)
    msg.latitude_deg = s.latitude_deg.astype(float).tolist()
    msg.longitude_deg = s.longitude_deg.astype(float).tolist()
    msg.cell_area_m2 = s.cell_area_m2.astype(float).tolist()
    msg.s_mean = s.s_mean.astype(float).tolist()
    msg.s_sigma = s.s_sigma.astype(float).tolist()
    msg.visible = [True] * s.cells.size
    msg.in_shadow = s.passed.astype(bool).tolist()
    msg.n_sigma = 1.0 if s.scenario == "qcs_secure" else float(p.n_sigma)
    msg.n_runs = int(p.n_runs)
    msg.t_acq_s = float(p.t_acq_s)
    msg.visibility_area_m2 = s.visibility_area_m2
    msg.shadow_area_m2 = s.shadow_area_m2
    msg.subsatellite_latitude_deg, msg.subsatellite_longitude_deg = map(float, s.subsatellite_deg)
    msg.qber = s.qber.astype(float).tolist()
    msg.n_undefined_runs = s.n_undefined.astype(np.int32).tolist()
    msg.t_bin_s = [] if s.t_bin_s is None else s.t_bin_s.astype(float).tolist()
    msg.shadow_fraction = s.fraction
    msg.edge_density = s.edge_density
    msg.accidental_model = p.accidental_model
    msg.swap_probability = float(p.p_sw)
    return msg


class ShadowNode(Node):

    def __init__(self):
        super().__init__("shadow")
        cfg = common.load_node_config(self, "constellation, hardware, bell, shadow")
        path = cfg["_path"]
        self.cfg = cfg
        s = cfg["shadow"]
        self.declare_parameter("period_s", s["period_s"], common.float_param(
            "sim seconds between published shadows", 0.01, 1e6))
        self.declare_parameter("grid_step_deg", s["grid_step_deg"], common.float_param(
            "grid step, degrees (180 / step a whole number)", 0.05, 10.0, read_only=True))
        self.declare_parameter("grid_kind", s["grid_kind"], ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, read_only=True,
            description=f"grid kind: {', '.join(GRID_KINDS)}"))
        self.declare_parameter("scenarios", s["scenarios"], ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
            description=f"scenarios published on /shadows/<scenario>: {', '.join(sh.SCENARIOS)}"))
        self.declare_parameter("reference_station", s["reference_station"], ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description="reference of double_downlink/swap/qber/constellation: a station id "
                        "or 'subsatellite'"))
        self.declare_parameter("workers", s["workers"], ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, read_only=True,
            description="processes a snapshot's Monte Carlo runs in (same shadows for any "
                        "number; 1: this process)",
            integer_range=[IntegerRange(from_value=1, to_value=256, step=1)]))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.scenarios = list(self.get_parameter("scenarios").value)
        bad = [x for x in self.scenarios if x not in sh.SCENARIOS]
        if bad:
            raise ConfigError(f"{path}: shadow.scenarios: unknown {bad} "
                              f"(known: {', '.join(sh.SCENARIOS)})")
        self.params = sh.ShadowParams.from_config(cfg).with_(
            workers=int(self.get_parameter("workers").value))
        self.seed = int(cfg["seed"])
        try:
            self.grid = make_grid(self.get_parameter("grid_step_deg").value,
                                  self.get_parameter("grid_kind").value)
        except ValueError as e:
            raise ConfigError(f"{path}: shadow.grid_step_deg: {e}") from None
        self._grids = {(self.grid.step_deg, self.grid.kind): self.grid}
        self.model = EphemerisModel.from_config(cfg)
        self.registry = StationRegistry(station_from_dict(d) for d in cfg["ground_stations"])
        self.latest = None          # (unix_ns, ids, pos, vel) of the newest ephemeris
        self._next_ns = None
        self.counts = {"ephemerides": 0, "snapshots": 0, "shadows_published": 0,
                       "service_calls": 0, "service_refusals": 0, "skipped_referenced": 0,
                       "satellites_dropped": 0, "snapshot_errors": 0}
        self.last_wall_s = 0.0
        self.last_problem = ""

        self.pubs = {x: self.create_publisher(BellShadow, shadow_topic(x), common.RELIABLE)
                     for x in self.scenarios}
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Ephemeris, common.TOPIC_EPHEMERIS, self._on_ephemeris,
                                 common.RELIABLE)
        self.create_subscription(GroundStationArray, common.TOPIC_GROUND_STATIONS,
                                 self._on_stations, common.LATCHED)
        self.create_service(ComputeShadow, SERVICE_COMPUTE, self._on_compute)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.get_logger().info(
            f"shadows {self.scenarios} on a {self.grid.kind} {self.grid.step_deg:g} deg grid "
            f"({len(self.grid)} cells) every {self.get_parameter('period_s').value:g} sim s")

    # ------------------------------------------------------------------ inputs
    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "reference_station" and p.value != sh.SUBSATELLITE \
                    and p.value not in self.registry:
                return SetParametersResult(successful=False,
                                           reason=f"reference_station: unknown station {p.value!r}")
        return SetParametersResult(successful=True)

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
        ns = time_ns(msg.header.stamp)
        ids = [s.id for s in msg.satellites]
        pos = np.array([s.position_ecef_m for s in msg.satellites], float).reshape(-1, 3)
        vel = np.array([s.velocity_ecef_mps for s in msg.satellites], float).reshape(-1, 3)
        self.counts["ephemerides"] += 1
        ok = np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
        if not ok.all():
            bad = [i for i, k in zip(ids, ok) if not k]
            self.counts["satellites_dropped"] += len(bad)
            self.last_problem = f"ephemeris at {ns} ns: non-finite state of {bad}; left out"
            self.get_logger().warning(self.last_problem)
            ids = [i for i, k in zip(ids, ok) if k]
            pos, vel = pos[ok], vel[ok]
        self.latest = (ns, ids, pos, vel)
        if not ids:
            return
        if self._next_ns is not None and ns < self._next_ns - int(
                self.get_parameter("period_s").value * 1e9):
            self._next_ns = None  # sim time jumped back (restart): start over
        if self._next_ns is None or ns >= self._next_ns:
            self._next_ns = ns + int(round(self.get_parameter("period_s").value * 1e9))
            self._snapshot(ns, ids, pos, vel)

    def _reference(self, ref_id: str):
        if ref_id == sh.SUBSATELLITE:
            return sh.SUBSATELLITE
        for st in self.registry:
            if st.id == ref_id:
                return st
        raise KeyError(ref_id)

    # ------------------------------------------------------------------ shadows
    def _compute(self, scenario, ns, ids, pos, vel, params, grid, ref):
        rng = sh.shadow_instant_seed(self.seed, ns, sh.SCENARIOS.index(scenario))
        return sh.compute_shadows(rng, scenario, ids, pos, vel, ns, grid, params, ref)

    def _snapshot(self, ns, ids, pos, vel) -> None:
        t0 = time.monotonic()
        ref_id = self.get_parameter("reference_station").value
        for scenario in self.scenarios:
            ref = sh.SUBSATELLITE
            if scenario in sh.REFERENCED:
                try:
                    ref = self._reference(ref_id)
                except KeyError:
                    self.counts["skipped_referenced"] += 1
                    self.last_problem = (f"{scenario}: reference station {ref_id!r} is not "
                                         "registered; shadow skipped")
                    self.get_logger().warning(self.last_problem)
                    continue
            try:
                shadows = self._compute(scenario, ns, ids, pos, vel, self.params, self.grid, ref)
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
        if r.scenario not in sh.SCENARIOS:
            raise ValueError(f"scenario: {r.scenario!r} is not one of {', '.join(sh.SCENARIOS)}")
        p = self.params
        over = {}
        checks = (("t_acq_s", r.t_acq_s, "t_acq_s", lambda v: v >= 0, lambda v: v > 0),
                  ("n_sigma", r.n_sigma, "n_sigma", lambda v: v >= 0, lambda v: True),
                  ("background_rate_hz", r.background_rate_hz, "background_hz",
                   lambda v: v >= 0, lambda v: True),
                  ("dark_count_rate_hz", r.dark_count_rate_hz, "dark_count_hz",
                   lambda v: v >= 0, lambda v: True),
                  ("swap_probability", r.swap_probability, "p_sw", lambda v: v >= 0,
                   lambda v: v <= 1))
        for name, value, key, given, valid in checks:
            if not np.isfinite(value):
                raise ValueError(f"{name}: {value!r} is not a finite number")
            if given(value):
                if not valid(value):
                    raise ValueError(f"{name}: {value!r} is out of range")
                over[key] = float(value)
        if r.n_runs:
            if r.n_runs < 2 or r.n_runs > 100000:
                raise ValueError(f"n_runs: {r.n_runs} is outside 2..100000")
            over["n_runs"] = int(r.n_runs)
        if r.accidental_model:
            if r.accidental_model not in ("physical", "paper"):
                raise ValueError(f"accidental_model: {r.accidental_model!r} is not physical "
                                 "or paper")
            over["accidental_model"] = r.accidental_model
        if "dark_count_hz" in over:
            over["sat_dark_count_hz"] = over["dark_count_hz"]
        try:
            params = p.with_(**over)
        except ValueError as e:
            raise ValueError(f"parameters: {e}") from None
        grid = self.grid
        if r.grid_step_deg >= 0 and r.grid_step_deg != grid.step_deg:
            key = (float(r.grid_step_deg), grid.kind)
            if key not in self._grids:
                if not 0.05 <= r.grid_step_deg <= 10.0:
                    raise ValueError(f"grid_step_deg: {r.grid_step_deg!r} is outside 0.05..10")
                try:
                    self._grids[key] = make_grid(r.grid_step_deg, grid.kind)
                except ValueError as e:
                    raise ValueError(f"grid_step_deg: {e}") from None
            grid = self._grids[key]
        ref_id = r.reference_id or self.get_parameter("reference_station").value
        ref = sh.SUBSATELLITE
        if r.scenario in sh.REFERENCED:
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
                      stations=len(self.registry), last_problem=self.last_problem)
        level = common.WARN if self.last_problem else common.OK
        common.publish_diagnostics(self, self.diag_pub, [
            common.diagnostic_status(self, "shadow", level, self.last_problem or "ok", values)],
            self.get_clock().now().to_msg())


def main(args=None) -> int:
    return common.run(ShadowNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
