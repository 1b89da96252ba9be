#!/usr/bin/env python3
"""A ground station that joins a running bellshadow graph, publishes its own clicks, and prints
the Bell-test verdicts the graph computes for its links.

    python examples/ground_station_client.py --config config/link_graph.yaml \\
        --id philly --latitude-deg 39.9526 --longitude-deg -75.1652 --duration-s 700

What it does, in the order a real station would:

1. registers itself with ``/ground_stations/register`` (JOIN) as ``hardware_in_the_loop``, with
   its own node name as ``source_node``, so the graph stops emulating its end of its links
   (``/links/<sat>__<id>/clicks/b``) and takes that end's clicks from this node only; it keeps
   the token the JOIN returns;
2. for every acquisition window of the graph's schedule (from the config's ``bell`` and
   ``link_emulator`` sections) in which one of its links is visible, publishes a
   ``DetectorClicks`` message for its end, with its sequence number, window index, light time
   and analyser angles;
3. prints every ``BellTest`` the graph publishes on ``/links/<link>/bell``;
4. on exit (after ``--tests`` verdicts, ``--duration-s`` sim seconds, or Ctrl-C) leaves the
   registry (LEAVE, with the token: nobody else can remove the station).

The clicks: a real station publishes what its time tagger recorded.  This example has no
telescope, so it stands in for one: it draws its end of each window with the library
(:func:`bellshadow_ros.core.graph.window.click_window`) from the per-window generator
``(seed, link id, window index)`` that the graph's emulator uses for the satellite's end, so
that its clicks are correlated with the satellite's as real entangled photons would be.  Replace
:meth:`StationClient.clicks_for_window` with your time tagger's output.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from bellshadow_msgs.msg import (
    BellTest,
    BellTestArray,
    DetectorClicks,
    GroundStation,
    LinkGeometryArray,
)
from bellshadow_msgs.srv import RegisterGroundStation
from bellshadow_ros.core import graph as em
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.earth.stations import station_from_dict
from bellshadow_ros.core.graph.ephemeris import satellites_from_config
from bellshadow_ros.core.physics.channel import hardware_from_config
from bellshadow_ros.nodes import common
from bellshadow_ros.nodes.common import (
    STREAM,
    TOPIC_BELL_TESTS,
    namespace_args,
    topic_bell,
    topic_clicks,
)
from bellshadow_ros.nodes.common.convert import samples_from_msg
from bellshadow_ros.nodes.common.windows import clicks_msg


class StationClient(Node):

    def __init__(self, args):
        super().__init__(f"station_{args.id}",
                         cli_args=["--ros-args", *namespace_args(args.namespace)],
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.args = args
        cfg = load_config(args.config)
        self.cfg = cfg
        self.seed = cfg["seed"]
        self.schedule = em.schedule_from_config(cfg)
        self.phys = em.PhysicsParams.from_config(cfg)
        self.hw = hardware_from_config(cfg)
        d = dict(id=args.id, latitude_deg=args.latitude_deg, longitude_deg=args.longitude_deg,
                 height_m=args.height_m, background_rate_hz=args.background_rate_hz,
                 dark_count_rate_hz=args.dark_count_rate_hz,
                 setting_angles_deg=args.setting_angles_deg, hardware_in_the_loop=True,
                 source_node=self.get_fully_qualified_name())   # the graph takes clicks from us
        self.station = station_from_dict(d)          # refuses bad values before asking the graph
        self.history = em.GeometryHistory(
            600, max_span_ns=int(1e9 / cfg["ephemeris"]["rate_hz"]))   # as the emulator does
        self.links = {}        # link id -> (LinkSpec, Settings)
        self.pubs = {}
        self.seq = {}
        self.last_k = None
        self.verdicts = []
        self.done = False
        self.registered = False
        self.token = ""        # returned by the JOIN; the LEAVE must carry it
        self.client = self.create_client(RegisterGroundStation, common.SERVICE_REGISTER)
        # subscribe to the verdicts of every link this station can have before producing
        # anything: verdict topics are volatile, a reader the graph has not yet discovered
        # misses what is published meanwhile
        for sat in satellites_from_config(cfg):
            lid = f"{sat.id}__{self.station.id}"
            self.create_subscription(BellTest, topic_bell(lid), self._on_bell, STREAM)
        self.summary = self.create_subscription(BellTestArray, TOPIC_BELL_TESTS,
                                                lambda m: None, common.RELIABLE)
        self.create_subscription(LinkGeometryArray, common.TOPIC_LINK_GEOMETRY, self._on_geometry,
                                 common.RELIABLE)
        self.create_timer(0.02, self._step)

    # ----------------------------------------------------------------- registry
    def call(self, action) -> RegisterGroundStation.Response:
        st = self.station
        req = RegisterGroundStation.Request(action=action, station=GroundStation(
            id=st.id, latitude_deg=st.latitude_deg, longitude_deg=st.longitude_deg,
            height_m=st.height_m, telescope_radius_m=st.telescope_radius_m,
            detector_efficiency=st.detector_efficiency, background_rate_hz=st.background_rate_hz,
            dark_count_rate_hz=st.dark_count_rate_hz, elevation_mask_deg=st.elevation_mask_deg,
            setting_angles_deg=list(st.setting_angles_deg),
            setting_probabilities=list(st.setting_probabilities), hardware_in_the_loop=True,
            source_node=st.source_node), token=self.token)
        if not self.client.wait_for_service(timeout_sec=30.0):
            name = self.resolve_service_name(common.SERVICE_REGISTER)
            raise RuntimeError(f"service {name} not available")
        future = self.client.call_async(req)
        rclpy.spin_until_future_complete(self, future, timeout_sec=30.0)
        if not future.done():
            raise RuntimeError("registration call timed out")
        return future.result()

    def register(self, discovery_timeout_s=10.0):
        # the bell_test node is there (its summary topic is matched): it has had the time to
        # discover this process's verdict readers before any link of this station exists
        deadline = time.monotonic() + discovery_timeout_s
        while self.summary.get_publisher_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.05)
        if self.summary.get_publisher_count() == 0:
            print(f"warning: no bell_test node seen on "
                  f"{self.resolve_topic_name(TOPIC_BELL_TESTS)} after "
                  f"{discovery_timeout_s:g} s; registering anyway", flush=True)
        r = self.call(RegisterGroundStation.Request.JOIN)
        if not r.accepted:
            raise RuntimeError(f"registration refused: {r.reason}")
        self.registered, self.token = True, r.token
        print(f"registered {self.station.id} at {self.station.latitude_deg:.4f}, "
              f"{self.station.longitude_deg:.4f} (hardware in the loop)", flush=True)
        self.print_passes()

    def print_passes(self):
        """When the satellites are up over this station in the run (Skyfield's find_events):
        before a pass the graph's tests of this station's links have no S (no coincidences)."""
        from bellshadow_ros.core.earth.passes import station_passes
        from bellshadow_ros.core.earth.time import utc_to_unix_ns
        t = self.cfg["time"]
        span_s = t["duration_s"] or 86400.0
        start_ns = self.schedule.epoch_ns
        passes = station_passes(satellites_from_config(self.cfg), self.station, t["start_utc"],
                                span_s)
        if not passes:
            print(f"no satellite rises above {self.station.id} in the run's first {span_s:g} s: "
                  "every verdict will be undefined (S = NaN)", flush=True)
        for p in passes[:3]:
            rise_s = (utc_to_unix_ns(p.rise_utc, "rise") - start_ns) / 1e9
            top_s = (utc_to_unix_ns(p.culmination_utc, "culmination") - start_ns) / 1e9
            print(f"pass: {p.satellite_id} rises {p.rise_utc} (sim {rise_s:.0f} s), culminates "
                  f"at {p.max_elevation_deg:.1f} deg at sim {top_s:.0f} s, sets {p.set_utc}; "
                  "until it is well up its tests have too few coincidences for an S",
                  flush=True)
        if len(passes) > 3:
            print(f"  ... and {len(passes) - 3} more passes in the run's first {span_s:g} s",
                  flush=True)

    def leave(self):
        if self.registered:
            r = self.call(RegisterGroundStation.Request.LEAVE)
            print(f"left the registry: {'ok' if r.accepted else r.reason}", flush=True)

    # ----------------------------------------------------------------- links
    def _on_geometry(self, msg):
        stamp, samples = samples_from_msg(msg)
        mine = {lid: s for lid, s in samples.items() if lid.endswith(f"__{self.station.id}")}
        if not mine or not self.history.add(stamp, mine):
            return
        if self.last_k is None:
            first = -(-(stamp - self.schedule.epoch_ns) // self.schedule.t_acq_ns)
            self.last_k = max(first, 0) - 1
        for lid in mine:
            if lid in self.links:
                continue
            sat = lid.split("__")[0]
            scenario = self.cfg["link_emulator"]["scenario"]
            if scenario not in ("single_downlink", "single_uplink"):
                scenario = "single_downlink"
            spec = em.LinkSpec(lid, scenario, sat, (self.station.id,), em.MODE_CLICK, ("b",))
            settings = em.settings_for(spec, {self.station.id: self.station},
                                       self.cfg["bell"]["key_settings"])
            self.links[lid] = (spec, settings)
            self.pubs[lid] = self.create_publisher(DetectorClicks, topic_clicks(lid, "b"), STREAM)
            print(f"link {lid}: publishing {self.resolve_topic_name(topic_clicks(lid, 'b'))}, "
                  f"verdicts from {self.resolve_topic_name(topic_bell(lid))}", flush=True)

    def clicks_for_window(self, spec, settings, k, wl):
        """This end's clicks of window k: ``(times_ps, setting, outcome)`` (the stand-in)."""
        w = em.click_window(self.seed, spec.link_id, k, wl, settings, self.phys)
        return w.b

    def _step(self):
        if self.last_k is None or self.history.latest_ns is None:
            return
        until = min(self.get_clock().now().nanoseconds, self.history.latest_ns)
        for k in self.schedule.due(self.last_k, until, 2000):
            t0, t1 = self.schedule.start_ns(k), self.schedule.end_ns(k)
            for lid, (spec, settings) in self.links.items():
                samples = self.history.link_samples(spec, t0)
                if samples is None:
                    continue
                wl = em.window_budget(spec, samples, {self.station.id: self.station}, self.hw,
                                      self.cfg["hardware"]["sat_background_rate_hz"])
                if wl is None:
                    continue
                times, setting, outcome = self.clicks_for_window(spec, settings, k, wl)
                seq = self.seq.get(lid, 0)
                self.seq[lid] = seq + 1
                self.pubs[lid].publish(clicks_msg(
                    lid, "b", self.station.id, t0, t1, k, seq, wl.light_time_b_s,
                    wl.light_time_rate_b, settings.angles_b_deg, times, setting, outcome))
            self.last_k = k
        if self.args.duration_s > 0 and self.history.latest_ns is not None:
            if self.get_clock().now().nanoseconds \
                    >= self.schedule.epoch_ns + self.args.duration_s * 1e9:
                self.done = True

    def _on_bell(self, m):
        self.verdicts.append(m)
        head = f"verdict {m.link_id} windows {m.first_window_index}-{m.last_window_index}: "
        if math.isfinite(m.s_mean):
            print(f"{head}S = {m.s_mean:.3f} +- {m.s_sigma:.3f}, QBER {m.qber:.3f}, "
                  f"{m.n_undefined_runs} undefined runs, n_sigma {m.n_sigma:g}: "
                  f"{'PASS' if m.passed else 'FAIL'}", flush=True)
        else:
            print(f"{head}S undefined: {m.n_undefined_runs} of {m.n_runs} runs without a "
                  "coincidence in every setting pair (the satellite is low or not up): FAIL",
                  flush=True)
        if self.args.tests and len(self.verdicts) >= self.args.tests:
            self.done = True


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--config", required=True, help="the graph's project YAML")
    p.add_argument("--id", required=True, help="station id (letters, digits, _)")
    p.add_argument("--latitude-deg", type=float, required=True)
    p.add_argument("--longitude-deg", type=float, required=True)
    p.add_argument("--height-m", type=float, default=0.0)
    p.add_argument("--background-rate-hz", type=float, default=1e4)
    p.add_argument("--dark-count-rate-hz", type=float, default=100.0)
    p.add_argument("--setting-angles-deg", type=float, nargs="+",
                   default=[0.0, 45.0, -22.5, 22.5])
    p.add_argument("--tests", type=int, default=0, help="stop after this many verdicts (0: never)")
    p.add_argument("--namespace", default="/",
                   help="the graph's namespace (bellshadow launch --namespace; default: /)")
    p.add_argument("--duration-s", type=float, default=0.0,
                   help="stop at this sim time after the schedule's epoch (0: never)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    rclpy.init()
    node = StationClient(args)
    code = 0
    try:
        node.register()
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
        passed = sum(v.passed for v in node.verdicts)
        print(f"done: {len(node.verdicts)} verdicts, {passed} passed", flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        code = 1
    finally:
        try:
            node.leave()
        except Exception as e:  # the graph may already be gone
            print(f"could not leave: {e}", file=sys.stderr, flush=True)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
