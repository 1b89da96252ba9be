#!/usr/bin/env python3
"""A ground station that joins a running bellshadow graph, publishes its own clicks, and prints
the Bell-test verdicts the graph computes for its links.

    python examples/ground_station_client.py \\
        --id philly --latitude-deg 39.9526 --longitude-deg -75.1652 --duration-s 700

It needs rclpy, numpy, the messages (``bellshadow_msgs``) and the station kit
(``bellshadow_station``, docs/station.md) only: not ``bellshadow_ros``.  What it does, in the
order a real station would:

1. learns the graph: its window schedule (the nodes' parameters), its satellites (one
   ``constellation/ephemeris`` message), so its links ``<sat>__<id>``;
2. subscribes to its verdicts (``stations/<id>/bell``: every link's, whatever satellite),
   then registers with ``/ground_stations/register`` (JOIN) as ``hardware_in_the_loop`` with
   its own node name as ``source_node``: the graph stops emulating its end and takes that
   end's clicks (``stations/<id>/clicks``, each window naming its link) from this node only;
   it keeps the token the JOIN returns;
3. prints when each link is up (``links/geometry``: visible, elevation) and every verdict;
4. publishes a ``DetectorClicks`` for its end of every window its telescope recorded;
5. on exit (after ``--tests`` verdicts, ``--duration-s`` sim seconds, or Ctrl-C) leaves the
   registry (LEAVE, with the token: nobody else can remove the station).

The clicks: a real station publishes what its time tagger recorded.  This example has no
telescope, so it stands in for one (:class:`StandInTelescope`): the graph's emulator still
draws this station's end of each window, entangled with the satellite's end, and publishes it
on ``links/<link>/emulated_clicks/b`` while someone reads it; the stand-in republishes each
window as the station's own clicks.  Replace it with your time tagger's output: for window k of
a visible link, ``station.publish_clicks(link, k, times_ps, setting, outcome, light_time_s,
light_time_rate)``.
"""

from __future__ import annotations

import argparse
import math
import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from bellshadow_station import (
    SIM_TIME,
    Station,
    StationInfo,
    namespace_args,
    topic_bell,
    topic_clicks,
    topic_station_bell,
    topic_station_clicks,
)


class StandInTelescope:
    """The graph's emulated clicks of this station's end, republished as the station's own."""

    def __init__(self, station: Station, log):
        self.station, self.log = station, log
        self.windows = 0

    def on_window(self, link: str, m) -> None:
        """One emulated window of ``link`` (DetectorClicks): the station's clicks of window
        ``m.window_index``."""
        sch = self.station.schedule
        k = int(m.window_index)
        if m.link_id != link:
            self.log(f"warning: {link}: a window of link {m.link_id!r} on its topic: skipped")
            return
        if m.window_start_ns != sch.start_ns(k) or not sch.is_active(k):
            self.log(f"warning: {m.link_id} window {k} is not one of the schedule's: skipped")
            return
        if list(m.setting_angles_deg) != [float(a) for a in self.station.info.setting_angles_deg]:
            self.log(f"warning: {m.link_id} window {k}: the graph's angles "
                     f"{list(m.setting_angles_deg)} are not this station's: skipped")
            return
        try:
            self.station.publish_clicks(m.link_id, k, m.time_tags_ps, m.setting_index,
                                        m.outcome, m.light_time_s, m.light_time_rate)
        except (ValueError, TypeError, AssertionError) as e:   # a message no station could send
            self.log(f"warning: {m.link_id} window {k}: not republished ({e})")
            return
        self.windows += 1


class Passes:
    """Prints when each of the station's links rises and sets (``links/geometry``)."""

    def __init__(self, epoch_ns: int, log):
        self.epoch_ns, self.log = epoch_ns, log
        self.up = {}              # link id -> highest elevation so far (deg) while visible

    def on_geometry(self, stamp_ns: int, links: dict) -> None:
        """``links``: the station's links of one sample; one missing is not visible then."""
        t = (stamp_ns - self.epoch_ns) / 1e9
        for lid in [lid for lid in self.up if lid not in links]:
            self.log(f"pass: {lid} down at sim {t:.0f} s (highest {self.up.pop(lid):.1f} deg)")
        for lid, g in links.items():
            el = math.degrees(g.elevation_rad)
            if g.visible and lid not in self.up:
                self.log(f"pass: {lid} up at sim {t:.0f} s (elevation {el:.1f} deg); until it "
                         "is well up its tests have too few coincidences for an S")
                self.up[lid] = el
            elif g.visible:
                self.up[lid] = max(self.up[lid], el)
            elif lid in self.up:
                self.log(f"pass: {lid} down at sim {t:.0f} s (highest {self.up.pop(lid):.1f} deg)")


def print_verdict(m) -> None:
    head = f"verdict {m.link_id} windows {m.first_window_index}-{m.last_window_index}: "
    if math.isfinite(m.s_mean):
        print(f"{head}S = {m.s_mean:.3f} +- {m.s_sigma:.3f}, QBER {m.qber:.3f}, "
              f"{m.n_undefined_runs} undefined runs, n_sigma {m.n_sigma:g}: "
              f"{'PASS' if m.passed else 'FAIL'}", flush=True)
    else:
        print(f"{head}S undefined: {m.n_undefined_runs} of {m.n_runs} runs without a "
              "coincidence in every setting pair (the satellite is low or not up): FAIL",
              flush=True)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--id", required=True, help="station id (letters, digits, _)")
    p.add_argument("--latitude-deg", type=float, required=True)
    p.add_argument("--longitude-deg", type=float, required=True)
    p.add_argument("--height-m", type=float, default=0.0)
    # this example station's telescope and detectors (the registry checks every value)
    p.add_argument("--telescope-radius-m", type=float, default=0.6)
    p.add_argument("--detector-efficiency", type=float, default=0.5)
    p.add_argument("--background-rate-hz", type=float, default=1e4)
    p.add_argument("--dark-count-rate-hz", type=float, default=100.0)
    p.add_argument("--elevation-mask-deg", type=float, default=0.0)
    p.add_argument("--setting-angles-deg", type=float, nargs="+",
                   default=[0.0, 45.0, -22.5, 22.5])
    p.add_argument("--tests", type=int, default=0, help="stop after this many verdicts (0: never)")
    p.add_argument("--namespace", default="/",
                   help="the graph's namespace (bellshadow launch --namespace; default: /)")
    p.add_argument("--duration-s", type=float, default=0.0,
                   help="stop at this sim time after the schedule's epoch (0: never)")
    p.add_argument("--per-link-topics", action="store_true",
                   help="publish on links/<link>/clicks/b and read links/<link>/bell, the "
                        "older per-link contract (default: stations/<id>/clicks and .../bell)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)

    def log(line):
        print(line, flush=True)

    rclpy.init()
    node = rclpy.create_node(f"station_{args.id}",
                             cli_args=["--ros-args", *namespace_args(args.namespace)],
                             parameter_overrides=[SIM_TIME])
    station = Station(node, StationInfo(
        args.id, args.latitude_deg, args.longitude_deg, args.height_m, args.telescope_radius_m,
        args.detector_efficiency, args.background_rate_hz, args.dark_count_rate_hz,
        args.elevation_mask_deg, tuple(args.setting_angles_deg)),
        per_link_topics=args.per_link_topics)
    verdicts = []
    done = [False]

    def on_bell(m):
        verdicts.append(m)
        print_verdict(m)
        if args.tests and len(verdicts) >= args.tests:
            done[0] = True

    code = 0
    try:
        if not station.wait_for_graph(10.0):
            log(f"warning: no bell_test node seen on {node.resolve_topic_name('bell_tests')} "
                "after 10 s; registering anyway")
        schedule = station.fetch_schedule()
        links = station.link_ids(station.satellites())
        telescope = StandInTelescope(station, log)
        if not args.per_link_topics:
            station.watch_station_verdicts(on_bell)
        for lid in links:
            if args.per_link_topics:
                station.watch_verdicts(lid, on_bell)
            station.watch_emulated_clicks(lid, lambda m, lid=lid: telescope.on_window(lid, m))
        station.watch_geometry(Passes(schedule.epoch_ns, log).on_geometry)
        station.join()
        log(f"registered {args.id} at {args.latitude_deg:.4f}, {args.longitude_deg:.4f} "
            f"(hardware in the loop), windows of {schedule.t_acq_s:g} s")
        if args.per_link_topics:
            for lid in links:
                log(f"link {lid}: publishing {node.resolve_topic_name(topic_clicks(lid))}, "
                    f"verdicts from {node.resolve_topic_name(topic_bell(lid))}")
        else:
            log(f"links {', '.join(links)}: clicks published on "
                f"{node.resolve_topic_name(topic_station_clicks(args.id))}, verdicts from "
                f"{node.resolve_topic_name(topic_station_bell(args.id))}")
        end_ns = schedule.epoch_ns + int(args.duration_s * 1e9)
        while rclpy.ok() and not done[0]:
            station.spin_once(0.1)
            if args.duration_s > 0 and node.get_clock().now().nanoseconds >= end_ns:
                done[0] = True
        passed = sum(v.passed for v in verdicts)
        log(f"done: {telescope.windows} windows published, {len(verdicts)} verdicts, "
            f"{passed} passed")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        code = 1
    finally:
        try:
            if station.registered:
                why = station.leave()
                log(f"left the registry: {why or 'ok'}")
        except Exception as e:  # the graph may already be gone
            print(f"could not leave: {e}", file=sys.stderr, flush=True)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
