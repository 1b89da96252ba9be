"""Shared set-up of the link-graph tests: a synthetic overhead pass and library replay.

The probe node that listens to the graph is the ``probe`` fixture (conftest.py); ``Inbox`` is
in rosproc.py. :func:`run_pass` runs the graph's nodes as separate processes over the pass."""

from __future__ import annotations

import copy

import numpy as np
import yaml

from bellshadow_ros.core import graph as em
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.ephemeris import EphemerisModel
from bellshadow_ros.core.physics.channel import hardware_from_config

LINK = "ring_00__nyc"

# The default ring passes overhead New York City about 480 s after 00:00 (86 deg elevation),
# visible from about 140 s to 810 s.  Sim time starts at 00:01:00: 80 sim s for the nodes to
# discover each other first.
PASS_CONFIG = {
    "seed": 4242,
    "time": {"start_utc": "2026-06-21T00:01:00Z", "time_scale": 60.0},
    "constellation": {"synthetic": [{
        "kind": "polar_ring", "n_satellites": 1, "altitude_m": 500e3, "raan_deg": 197.0,
        "phase_deg": 12.2, "epoch_utc": "2026-06-21T00:00:00Z"}]},
    "station_defaults": {"background_rate_hz": 1e4, "dark_count_rate_hz": 100.0,
                         "setting_angles_deg": [0.0, 45.0, -22.5, 22.5]},
    "ground_stations": [{"id": "nyc", "latitude_deg": 40.7128, "longitude_deg": -74.006}],
    "ephemeris": {"rate_hz": 1.0},
    "bell": {"t_acq_s": 1e-3, "n_runs": 30, "n_sigma": 1.0},
    # each link's own topics (links/<id>/counts, .../bell), the compatibility contract these
    # tests read: test_data_plane shows the batched default gives the same tests
    "link_emulator": {"test_period_s": 10.0, "data_plane": "per_link"},
    # the graph these tests start (run_pass names its own): the ephemeris's start gate holds
    # sim time until they listen, and waits for no other (time.start_wait_s)
    "launch": {"nodes": ["ephemeris", "link_emulator", "coincidence", "bell_test"]},
}
PASS_END_S = 760.0   # sim seconds after start: the satellite has set at NYC


def run_pass(probe, path, nodes, end_s=470.0, during=None):
    """Start ``nodes`` and the ephemeris, listen until sim time ``end_s``; return the inboxes.

    The default 470 s covers the rise (horizon) and the zenith (about 420 s after start).
    The config's ``launch.nodes`` names the graph, as a user's would: the ephemeris holds sim
    time until those nodes listen."""
    from rosgraph_msgs.msg import Clock
    from rosproc import Inbox, NodeProcess, spin_until

    from bellshadow_msgs.msg import BellTest, CoincidenceCounts
    from bellshadow_ros.nodes import common
    from bellshadow_ros.nodes.common import STREAM, topic_bell, topic_counts
    from bellshadow_ros.nodes.common.convert import time_ns

    with open(path, encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    cfg.setdefault("launch", {})["nodes"] = ["ephemeris", *nodes]
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(cfg, f)
    counts = Inbox(probe, CoincidenceCounts, topic_counts(LINK), STREAM)
    tests = Inbox(probe, BellTest, topic_bell(LINK), common.VERDICTS)   # late match: kept
    clock = Inbox(probe, Clock, "/clock", common.CLOCK)
    # All at once: the ephemeris holds sim time at its start until the config's launch.nodes
    # read its state (its start gate), so the nodes start up while it does.
    procs = {n: NodeProcess(n, path) for n in nodes}
    procs["ephemeris"] = eph = NodeProcess("ephemeris", path)
    ready = {n: {"rerun_recorder": "recording to Rerun", "ephemeris": "sim start"}.get(n, "t_acq")
             for n in procs}
    try:
        # the probe spins meanwhile: it hears every window from the first
        spin_until(probe, lambda: all(ready[n] in p.output() or not p.alive()
                                      for n, p in procs.items()), 40.0)
        for n, p in procs.items():
            assert ready[n] in p.output(), p.output()
        lib = Library(path)
        end_ns = lib.model.start_unix_ns + int(end_s * 1e9)
        if during:
            during(procs, probe, clock, lib)
        ok = spin_until(probe, lambda: clock.msgs and time_ns(clock.msgs[-1].clock) >= end_ns,
                        60.0)
        assert ok, eph.output()[-3000:]
        # the consumers may lag the clock (a loaded machine): wait, bounded, for the test of
        # the windows 10 to 20 sim s before the end (one test every 10 s while visible)
        spin_until(probe, lambda: tests.msgs and tests.msgs[-1].window_start_ns
                   >= end_ns - int(20e9), 60.0)
        for n, p in procs.items():
            assert p.alive(), f"{n} died:\n{p.output()[-3000:]}"
        return counts, tests, lib, procs
    finally:
        for n, p in procs.items():
            p.stop()
            warnings = [x for x in p.output().splitlines() if "WARN" in x or "ERROR" in x]
            print(f"--- {n}: {len(warnings)} warnings", *warnings[:10], sep="\n")
            out = p.output()
            print(f"--- {n}: its last lines", *out.splitlines()[-12:], sep="\n")
            if "Error occurred" in out:
                i = out.index("Error occurred")
                print(out[max(0, i - 500): i + 2500])


def write_config(tmp_path, **overrides) -> str:
    cfg = copy.deepcopy(PASS_CONFIG)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            cfg[key].update(value)
        else:
            cfg[key] = value
    path = tmp_path / "link_graph.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


class Library:
    """Replays any window of the graph with the library alone (no ROS)."""

    def __init__(self, path: str):
        self.cfg = load_config(path)
        self.model = EphemerisModel.from_config(self.cfg)
        self.schedule = em.schedule_from_config(self.cfg)
        self.step_ns = int(1e9 / self.cfg["ephemeris"]["rate_hz"])
        self.hw = hardware_from_config(self.cfg)
        self.phys = em.PhysicsParams.from_config(self.cfg)
        self.stations = {s.id: s for s in self.model.registry}
        self._samples = {}
        self.sun = (em.SunBackgrounds(self.cfg["background"]["day_rate_hz"])
                    if self.cfg["background"]["model"] == "sun" else None)

    def add_station(self, st):
        self.stations[st.id] = st
        self.model.registry.join(st)
        self._samples.clear()

    def samples_at(self, stamp_ns):
        if stamp_ns not in self._samples:
            _, links = self.model.at_unix_ns(stamp_ns)
            self._samples[stamp_ns] = {
                lid: em.LinkSample(stamp_ns, bool(links.visible[i]), float(links.range_m[i]),
                                   float(links.range_rate_mps[i]), float(links.elevation_rad[i]),
                                   float(links.light_time_s[i]), float(links.eta_total[i]))
                for i, lid in enumerate(links.link_ids)}
        return self._samples[stamp_ns]

    def spec(self, link_id):
        sats = [s.id for s in self.model.constellation.satellites]
        for spec in em.plan_links(dict(self.cfg["link_emulator"], satellite_ids=[]), sats,
                                  list(self.stations.values())):
            if spec.link_id == link_id:
                return spec, em.settings_for(spec, self.stations, self.cfg["bell"]["key_settings"])
        raise KeyError(link_id)

    def bracket_stamps(self, t0):
        """The ephemeris' regular samples around ``t0`` (the emulator uses no other bracket)."""
        start = self.model.start_unix_ns
        s0 = start + (t0 - start) // self.step_ns * self.step_ns
        return s0, s0 + self.step_ns

    def window_link(self, spec, k):
        t0 = self.schedule.start_ns(k)
        s0, s1 = self.bracket_stamps(t0)
        a, b = self.samples_at(s0), self.samples_at(s1)
        samples = {g: em.interpolate_sample(a[g], b[g], t0) for g in spec.ground_links}
        return em.window_budget(spec, samples, self.stations, self.hw,
                                self.cfg["hardware"]["sat_background_rate_hz"],
                                self.cfg["link_emulator"]["swap_probability"],
                                None if self.sun is None else self.sun.at(t0, self.stations))

    def elevation_deg(self, link_id, t_ns):
        s = self.samples_at(self.model.start_unix_ns
                            + (t_ns - self.model.start_unix_ns) // self.step_ns * self.step_ns)
        return float(np.degrees(s[link_id].elevation_rad))

    def count_table(self, link_id, k):
        spec, settings = self.spec(link_id)
        return em.count_window(self.cfg["seed"], link_id, k, self.window_link(spec, k), settings,
                               self.phys)

    def click_table(self, link_id, k):
        spec, settings = self.spec(link_id)
        wl = self.window_link(spec, k)
        w = em.click_window(self.cfg["seed"], link_id, k, wl, settings, self.phys)
        return em.coincide_window(self.cfg["seed"], link_id, k,
                                  (*w.a, wl.light_time_a_s, wl.light_time_rate_a),
                                  (*w.b, wl.light_time_b_s, wl.light_time_rate_b),
                                  settings, self.phys.coincidence_window_s)
