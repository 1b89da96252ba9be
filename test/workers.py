"""The suite on pytest-xdist workers (`make test`: three), each in a network namespace of its own.

Every worker runs on the session's one domain (the controller's ``ROS_DOMAIN_ID``, which the
workers inherit) inside a network namespace with only its loopback up, so the graphs, probes
and /diagnostics of one worker never meet the other's. DDS goes over UDP there: Fast DDS's
shared-memory transport would cross namespaces (each namespace is a :class:`netns.LoopbackHost`,
as the sim-paced README runs use). Tests are handed out by group: a module's
tests stay together (its module fixtures run once), the modules sharing a session fixture
share a group, and the groups go out longest first, so the workers end together.
"""

import os
import subprocess
import sys

# Modules that share a session fixture (sim_paced_runs, quick_reproduction) run on one worker.
SHARED_GROUPS = {m: "reproduction" for m in (
    "test_default_run", "test_readme", "test_repro_networks", "test_repro_series",
    "test_repro_shadows", "test_sun_background")}

# Wall seconds per group on a 2-core machine, in a `make test` run (the three workers side by
# side: per-test wall times summed per group): only
# the order the groups are handed out in; a group not listed goes last.
MEASURED_S = {
    "test_colcon_workspace": 420, "reproduction": 260, "test_faults": 200,
    "test_rerun_browser": 140, "test_ground_station_client": 110, "test_link_graph": 105,
    "test_shards": 100, "test_rosbag": 96, "test_bag_recording": 70,
    "test_load_independence": 60, "test_constellation_bag": 58,
    "test_constellation_shards": 52, "test_multi_host": 51, "test_namespaces": 44,
    "test_link_inputs": 40, "test_click_batches": 40, "test_data_plane": 75,
    "test_config_fuzz": 34, "test_tabulated_engine": 33, "test_hostile_inputs": 30,
    "test_hostile_count_batches": 24, "test_planning_inputs": 10, "test_shadow_node": 22,
    "test_rerun_recorder": 21,
    "test_passes": 21, "test_parameters": 21, "test_launcher": 21, "test_markers": 17,
    "test_config_refusals": 17, "test_hostile_batches": 11, "test_passlaw": 9,
    "test_teardown_watchdog": 3,
}

_NAMESPACES_KEY = "bellshadow_worker_namespaces"


def group_of(module_name: str) -> str:
    return SHARED_GROUPS.get(module_name, module_name)


def isolate_workers(config) -> None:
    """On the controller of an xdist run: one loopback-only network namespace per ``popen``
    worker, the worker started in it. A run with no workers, or with workers of another
    kind, is left as it is."""
    import pytest
    if hasattr(config, "workerinput"):
        return
    specs = config.getoption("tx", None) or []
    if not specs or any(s != "popen" for s in specs):
        return
    from netns import LoopbackHost, NetnsError
    made = []
    setattr(config, _NAMESPACES_KEY, made)
    try:
        for i in range(len(specs)):
            made.append(LoopbackHost(f"xw{i}"))
    except NetnsError as e:
        release_workers(config)
        raise pytest.UsageError(
            f"make test runs its {len(specs)} workers each in a network namespace of its own "
            f"(one domain, no crosstalk), and one could not be made: {e}. Run the suite on one "
            f"worker instead: make test PYTEST_ARGS=-n0") from None
    config.option.tx = [f"popen//python=ip netns exec {host.name} {sys.executable}"
                        f"//env:FASTDDS_BUILTIN_TRANSPORTS=UDPv4" for host in made]
    _install_chromium_while_online()


def _install_chromium_while_online() -> None:
    """The browser tests' chromium, installed here if missing: the workers' namespaces have no
    route to the Debian mirror (the tests' own fixture installs it on a one-process run)."""
    if os.path.exists("/usr/bin/chromium"):
        return
    script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          "tools", "install_chromium.sh")
    print("installing chromium for the browser tests (tools/install_chromium.sh)", flush=True)
    subprocess.run(["bash", script], timeout=1500)


def release_workers(config) -> None:
    for host in getattr(config, _NAMESPACES_KEY, []):
        host.delete()


def mark_group(item) -> None:
    """``item`` in its module's group (``xdist_group``): marked as it is collected, before
    xdist names each test after its group."""
    import pytest
    if item.config.pluginmanager.hasplugin("xdist"):     # a workspace may not have it
        item.add_marker(pytest.mark.xdist_group(group_of(item.module.__name__)))


def order_groups(items) -> None:
    """The groups longest first, each in its collection order."""
    rank = {}
    for item in items:
        rank.setdefault(group_of(item.module.__name__), len(rank))
    items.sort(key=lambda it: (-MEASURED_S.get(group_of(it.module.__name__), 0),
                               rank[group_of(it.module.__name__)]))
