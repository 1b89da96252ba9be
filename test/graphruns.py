"""Runs of the shortened config/link_graph.yaml with `bellshadow launch`, and their Bell tests,
for the tests that compare runs (test_load_independence.py, test_data_plane.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import yaml
from rosproc import Inbox, LaunchRun, spin_until, write_graph_config

from bellshadow_msgs.msg import BellTest, BellTestArray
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


def shortened_link_graph(tmp_path, config="link_graph.yaml", start_utc=None, **sections) -> str:
    """``config/<config>`` (config/link_graph.yaml), DURATION_S sim s at TIME_SCALE (from
    ``start_utc`` if given), the four link nodes only, no recorder; ``sections``: keys to set,
    per section (``link_emulator={"data_plane": "per_link"}``)."""
    with open(os.path.join(REPO, "config", config), encoding="utf-8") as f:
        cfg = yaml.safe_load(f)
    cfg["time"].update(duration_s=DURATION_S, time_scale=TIME_SCALE)
    if start_utc:
        cfg["time"]["start_utc"] = start_utc
    for name, keys in sections.items():
        cfg.setdefault(name, {}).update(keys)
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


def run_graph(probe, path, links, namespace, batches=False) -> tuple:
    """``bellshadow launch`` to its end: every link's BellTests as the probe heard them (on
    its links/<id>/bell, and with ``batches`` on batches/bell too), the run's warnings, and
    the most topics under ``/<namespace>/links/`` with a publisher seen at once while it ran
    (the probe's own readers make topic names too)."""
    # transient local (the verdicts' own profile): a test published before the probe and
    # the bell publisher discovered each other on a loaded machine still reaches the probe
    tests = {lid: Inbox(probe, BellTest, f"/{namespace}/{common.topic_bell(lid)}",
                        common.VERDICTS) for lid in links}
    if batches:
        arrays = Inbox(probe, BellTestArray, f"/{namespace}/batches/bell", common.VERDICTS)
        tests["batches"] = arrays
    run = LaunchRun(path, "--namespace", namespace, "--nodes", NODES)
    most = [0]

    def ended():
        names = [n for n, _ in probe.get_topic_names_and_types()]
        most[0] = max(most[0], sum(n.startswith(f"/{namespace}/links/")
                                   and probe.count_publishers(n) > 0 for n in names))
        return run.proc.poll() is not None
    try:
        assert spin_until(probe, ended, 120.0), "the launch did not end in 120 s"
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
    got = {lid: list(tests[lid].msgs) for lid in links}
    for array in (tests["batches"].msgs if batches else []):
        for t in array.tests:
            got[t.link_id].append(t)
    for lid in got:          # in window order (a batch's arrays hold several links' tests)
        got[lid].sort(key=lambda t: t.first_window_index)
    return got, warnings, most[0]


def verdicts(tests) -> list:
    return [(t.link_id, t.first_window_index, t.last_window_index, t.first_sequence,
             t.last_sequence, t.n_runs, t.n_undefined_runs, list(t.s_per_run), t.s_mean,
             t.s_sigma, t.passed, t.qber, t.n_key, t.windows_lost, t.source) for t in tests]
