"""Same seed, same tests, whatever the load: config/link_graph.yaml (shortened), run with
`bellshadow launch` twice, once on a quiet machine and once beside two busy processes pinned to
cores 0 and 1, gives the same Bell tests on every link (link, windows, sequences, counts, S).

Which windows form a test is the schedule's grid (core/graph/assembly.py), so a late or missed
window could cost a test but never shift the others; here none may be missed."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import yaml
from rosproc import Inbox, LaunchRun, spin_until, write_graph_config

from bellshadow_msgs.msg import BellTest
from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.ephemeris import EphemerisModel
from bellshadow_ros.core.graph.plan import plan_links
from bellshadow_ros.nodes import common

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NODES = "ephemeris,link_emulator,coincidence,bell_test"
# the ring's satellite rises over the US east coast 40-80 sim s after the start and is near
# NYC's zenith at 420 s: 300 sim s at 30x hold about 20 tests a link, some passing
DURATION_S, TIME_SCALE = 300.0, 30.0
HOG = "import os, sys\nos.sched_setaffinity(0, {int(sys.argv[1])})\nwhile True:\n    pass\n"


def shortened_link_graph(tmp_path) -> str:
    with open(os.path.join(REPO, "config", "link_graph.yaml"), encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    cfg["time"].update(duration_s=DURATION_S, time_scale=TIME_SCALE)
    cfg["ground_stations_file"] = os.path.join(REPO, "config", cfg["ground_stations_file"])
    cfg.pop("recorder", None)
    cfg["launch"]["nodes"] = NODES.split(",")
    return write_graph_config(tmp_path, cfg)


def link_ids(path) -> list:
    """The links the graph plans (every satellite with every station, and the pairs)."""
    cfg = load_config(path)
    model = EphemerisModel.from_config(cfg)
    sats = [s.id for s in model.constellation.satellites]
    return [s.link_id for s in plan_links(dict(cfg["link_emulator"], satellite_ids=[]), sats,
                                          list(model.registry))]


def hogs() -> list:
    """Two busy processes, one pinned to each of cores 0 and 1."""
    return [subprocess.Popen([sys.executable, "-c", HOG, str(core)]) for core in (0, 1)]


def run_graph(probe, path, links, namespace) -> dict:
    """``bellshadow launch`` to its end; every link's BellTests as the probe heard them."""
    # transient local (the verdicts' own profile): a test published before the probe and
    # the bell publisher discovered each other on a loaded machine still reaches the probe
    tests = {lid: Inbox(probe, BellTest, f"/{namespace}/{common.topic_bell(lid)}",
                        common.VERDICTS) for lid in links}
    run = LaunchRun(path, "--namespace", namespace, "--nodes", NODES)
    try:
        assert spin_until(probe, lambda: run.proc.poll() is not None, 120.0), \
            "the launch did not end in 120 s"
        # bell_test had its tests acknowledged by the probe before it exited: they are in the
        # probe's reader; take them until none has come for 1 s (bounded)
        held = [-1]

        def idle():
            n = sum(len(inbox.msgs) for inbox in tests.values())
            if n == held[0]:
                return True
            held[0] = n
            return False
        deadline = time.monotonic() + 20.0
        while not spin_until(probe, lambda: False, 1.0) and not idle() \
                and time.monotonic() < deadline:
            pass
    finally:
        rc = run.finish()
        for inbox in tests.values():
            probe.destroy_subscription(inbox.sub)
    assert rc == 0, run.text()[-3000:]
    warnings = [x for x in run.lines if "WARN" in x or "ERROR" in x]
    return {lid: inbox.msgs for lid, inbox in tests.items()}, warnings


def verdicts(tests) -> list:
    return [(t.link_id, t.first_window_index, t.last_window_index, t.first_sequence,
             t.last_sequence, t.n_runs, t.n_undefined_runs, list(t.s_per_run), t.s_mean,
             t.s_sigma, t.passed, t.qber, t.n_key, t.windows_lost, t.source) for t in tests]


def test_the_same_seed_gives_the_same_tests_on_a_quiet_and_on_a_loaded_machine(probe, tmp_path):
    path = shortened_link_graph(tmp_path)
    links = link_ids(path)
    assert len(links) >= 4, links
    quiet, quiet_warnings = run_graph(probe, path, links, "quiet")
    busy = hogs()
    try:
        loaded, loaded_warnings = run_graph(probe, path, links, "loaded")
    finally:
        for p in busy:
            p.kill()
            p.wait(timeout=10)
    assert sum(len(t) for t in quiet.values()) >= 4 * 15, {k: len(v) for k, v in quiet.items()}
    for lid in links:
        a, b = ({t.first_window_index for t in run[lid]} for run in (quiet, loaded))
        assert a == b, (lid, "only quiet:", sorted(a - b), "only loaded:", sorted(b - a),
                        "quiet warnings:", quiet_warnings[:20], "loaded:", loaded_warnings[:20])
        np.testing.assert_equal(verdicts(loaded[lid]), verdicts(quiet[lid]), err_msg=lid)
    every = [t for tests in quiet.values() for t in tests]
    assert any(t.passed for t in every) and not all(t.passed for t in every)
    assert all(t.windows_lost == 0 for t in every)
