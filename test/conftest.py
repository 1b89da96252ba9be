"""Test session set-up: an isolated ROS 2 domain, and the fixtures shared by the test modules.

Plain helpers (node processes, probe nodes, ``Inbox``, ``spin_until``, ``free_port``) are in
``rosproc.py``; the link-graph and rerun-recorder scenes in ``linkgraph.py`` and
``rerunscene.py``. Test modules import those, never each other.
"""

import os
import signal

import pytest

from bellshadow_ros.core.procs import session_domain_id

# Every test session runs on one DDS domain on localhost only: the exported ROS_DOMAIN_ID
# (0-101) when one is set, a random one otherwise, so parallel runs rarely hear each other.
# Set before any rclpy import in this process; node processes started by the tests inherit it.
os.environ["ROS_DOMAIN_ID"] = session_domain_id()
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pytest_configure(config):
    """`make test`'s workers, each in a network namespace of its own (``workers.py``)."""
    from workers import isolate_workers
    isolate_workers(config)


def pytest_unconfigure(config):
    from workers import release_workers
    release_workers(config)


def pytest_itemcollected(item):
    from workers import mark_group
    mark_group(item)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    from workers import order_groups
    order_groups(items)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed test's report carries the digest of every `bellshadow launch` it ran (the
    launcher's lines, each node's warnings and last lines): an assertion message shows only
    the end of a run's output."""
    import sys
    outcome = yield
    rosproc = sys.modules.get("rosproc")
    if rosproc is None:
        return
    report = outcome.get_result()
    if report.failed and call.when in ("setup", "call"):
        for i, run in enumerate(rosproc.LAUNCH_RUNS):
            report.sections.append((f"bellshadow launch {i + 1}: digest", run.digest()))
    if call.when == "teardown":     # the runs that ended are this test's (or its module's)
        rosproc.LAUNCH_RUNS[:] = [r for r in rosproc.LAUNCH_RUNS if r.proc.poll() is None]


@pytest.fixture
def repo():
    return REPO


def _probe(request):
    """rclpy in this process with one node named after the test module (test_link_graph ->
    link_graph_probe). rosproc is imported here, not at the top, so collecting the tests that
    need no ROS does not import bellshadow_ros.launcher."""
    from rosproc import start_probe, stop_probe
    node = start_probe(request.module.__name__.removeprefix("test_") + "_probe")
    yield node
    stop_probe(node)


@pytest.fixture
def probe(request):
    """A probe node for one test (rclpy initialised and shut down around each test)."""
    yield from _probe(request)


@pytest.fixture(scope="module")
def ros(request):
    """A probe node shared by the tests of one module."""
    yield from _probe(request)


@pytest.fixture
def launched():
    """``launched(tmp_path, cfg, *args)`` starts `bellshadow launch` on ``cfg`` (a
    :class:`rosproc.LaunchRun`); whatever a test leaves running is stopped by pid afterwards."""
    from rosproc import LaunchRun, write_graph_config
    made = []

    def make(tmp_path, cfg, *args):
        made.append(LaunchRun(write_graph_config(tmp_path, cfg), *args))
        return made[-1]
    yield make
    for run in made:
        if run.proc.poll() is None:
            run.proc.send_signal(signal.SIGINT)
            run.finish()


@pytest.fixture(scope="session")
def quick_reproduction(tmp_path_factory):
    """``bellshadow reproduce all --quick --jobs 2`` run once, as a user runs it (two figures at
    once, the files the same as one at a time): the directory of its files (every figure's
    PNG, JSON and, where it has one, .rrd)."""
    import subprocess
    import sys
    out = tmp_path_factory.mktemp("reproduce_quick")
    r = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "reproduce", "all",
                        "--quick", "--jobs", "2", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    (out / "stdout.txt").write_text(r.stdout)
    return out


class SimPacedRuns:
    """The graph runs that sim time paces (the default run, and the README's other two),
    started side by side, each in a network namespace of its own (the session's one domain,
    no crosstalk) and a scratch directory: they wait on the clock, not on the CPU, so together
    they take the wall time of the longest. :meth:`result` waits for one."""

    def __init__(self, root_dir, repo):
        import shutil
        import sys

        from netns import LoopbackHost, NetnsError
        venv_bin = os.path.join(repo, ".venv", "bin")
        self.runs, self.hosts = {}, []
        plans = {
            # the default run as test_default_run reads it: a copy of the config folder
            "default": ([sys.executable, "-m", "bellshadow_ros.cli", "launch", "default.yaml",
                         "--summary-json", "summary.json"], ("config/*",)),
            # the README's other runs, as written, in a scratch copy of the repository (the
            # venv linked in, as bootstrapped; the same files `make run` bootstraps from, so
            # the venv's stamps match and the bootstrap has nothing to do)
            "walker": (["make", "run", "CONFIG=config/walker_100.yaml"],
                       ("config", "Makefile", "tools", "requirements.txt", "msg_defs",
                        "setup.py", "setup.cfg")),
            "link_graph": ([os.path.join(venv_bin, "bellshadow"), "launch",
                            "config/link_graph.yaml"], ("config",)),
        }
        try:
            for key, (command, files) in plans.items():
                d = root_dir / key
                d.mkdir()
                for name in files:
                    if name == "config/*":
                        for f in os.listdir(os.path.join(repo, "config")):
                            shutil.copy(os.path.join(repo, "config", f), d)
                        continue
                    src = os.path.join(repo, name)
                    (shutil.copytree if os.path.isdir(src) else shutil.copy)(src, d / name)
                if key == "walker":
                    os.symlink(os.path.join(repo, ".venv"), d / ".venv")
                try:
                    host = LoopbackHost(key[:4])
                except NetnsError as e:
                    pytest.fail(f"cannot make a network namespace for the {key} run: {e}")
                self.hosts.append(host)
                self.runs[key] = (*host.popen(command, d, d / "run.log"), d)
        except BaseException:
            self.close()
            raise

    def result(self, key, timeout_s=420.0):
        """``(return code, output, directory)`` of run ``key`` once it has ended."""
        proc, log, d = self.runs[key]
        proc.wait(timeout=timeout_s)
        log.seek(0)
        return proc.returncode, log.read(), d

    def close(self):
        for proc, log, _ in self.runs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, 15)
                proc.wait(timeout=30)
            log.close()
        for host in self.hosts:
            host.delete()


@pytest.fixture(scope="session")
def sim_paced_runs(tmp_path_factory):
    runs = SimPacedRuns(tmp_path_factory.mktemp("sim_paced_runs"),
                        os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    yield runs
    runs.close()
