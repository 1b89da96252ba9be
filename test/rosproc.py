"""Run bellshadow nodes as separate processes in tests, and talk to them from this one.

rclpy is imported only inside the helpers that use it, so conftest.py can import this module
lazily and tests that need no ROS never load it.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time

from bellshadow_ros.launcher import node_command, node_env


class NodeProcess:
    """One node in its own process; output goes to a temporary file read by :meth:`output`."""

    def __init__(self, name: str, config_path: str, params: dict | None = None,
                 ros_args: list | None = None):
        self.name = name
        self.log = tempfile.NamedTemporaryFile(prefix=f"{name}-", suffix=".log", delete=False)
        cmd = node_command(name, config_path, params) + list(ros_args or [])
        self.proc = subprocess.Popen(cmd, stdout=self.log,
                                     stderr=subprocess.STDOUT, start_new_session=True,
                                     env=node_env())

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        with open(self.log.name, encoding="utf-8", errors="replace") as f:
            return f.read()

    def wait_for_output(self, text: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.alive():
                return text in self.output()
            time.sleep(0.05)
        return False

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGINT by pid, then SIGKILL if it has not exited in time; returns the exit code."""
        if self.alive():
            os.kill(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        self.log.close()
        return self.proc.returncode

    def kill9(self) -> None:
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=5)


def start_probe(name: str):
    """``rclpy.init()`` in this process, and a node ``name`` to listen and publish from."""
    import rclpy
    from rclpy.node import Node
    rclpy.init()
    return Node(name)


def stop_probe(node) -> None:
    """Undo :func:`start_probe`: destroy ``node`` and shut rclpy down."""
    import rclpy
    node.destroy_node()
    rclpy.shutdown()


class Inbox:
    """Every message of one topic heard by ``node``, in arrival order, in ``msgs``."""

    def __init__(self, node, msg_type, topic, qos):
        self.msgs = []
        self.sub = node.create_subscription(msg_type, topic, self.msgs.append, qos)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_side_by_side(cases: dict, timeout_s: float = 400.0) -> dict:
    """Run each of ``cases`` (name -> a callable taking no argument) in a thread of its own, all
    at once (each in its own namespace: one domain, no crosstalk), and wait for them, bounded;
    each name's outcome: None, or what it raised (for its test to re-raise)."""
    import threading
    outcome = {}

    def drive(key):
        try:
            cases[key]()
            outcome[key] = None
        except BaseException as e:      # re-raised by the case's test
            outcome[key] = e
    threads = [threading.Thread(target=drive, args=(key,), daemon=True) for key in cases]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=timeout_s)
    return {key: outcome.get(key, TimeoutError(f"the {key} case did not end in "
                                               f"{timeout_s:g} s")) for key in cases}


def stop_group(proc, timeout_s: float = 30.0) -> None:
    """SIGINT to the process group of ``proc`` (started with start_new_session), then, if it
    has not ended within ``timeout_s``, SIGKILL."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def spin_until(node, predicate, timeout_s: float) -> bool:
    """Spin an rclpy node until ``predicate()`` is true or ``timeout_s`` has passed."""
    import rclpy
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()


def run_python(code: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout_s)


def write_graph_config(tmp_path, cfg) -> str:
    """``cfg`` as ``tmp_path/graph.yaml``; its path."""
    import yaml
    path = tmp_path / "graph.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


#: The launcher's line for a graph that ended with its run: the ephemeris's exit at the end of
#: its sim duration, or a node's exit 0 after the ephemeris announced the end (whichever exit
#: the launcher handles first: that order is the machine's load, not the run's).
RUN_ENDED = re.compile(r"^\[launch\] (ephemeris finished its sim duration|\w+ ended with the "
                       r"run \(the run ended at sim \S+ \(the clock owner announced its end\)\))"
                       r": stopping the graph", re.M)


def ended_with_the_run(text: str) -> bool:
    """True when the launcher's output ``text`` says the graph ended with its run."""
    return RUN_ENDED.search(text) is not None


#: The launcher runs started in this process: a failed test's report gets their digests
#: (conftest.py pytest_runtest_makereport).
LAUNCH_RUNS: list = []


class LaunchRun:
    """`bellshadow launch CONFIG [args]` in a subprocess (cwd: the config's folder); a thread
    collects its output lines."""

    def __init__(self, config_path: str, *args):
        import threading
        LAUNCH_RUNS.append(self)
        self.proc = subprocess.Popen([sys.executable, "-m", "bellshadow_ros.cli", "launch",
                                      config_path, *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     cwd=os.path.dirname(config_path))
        self.lines = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, pattern, timeout_s, after=0):
        """``(index, match)`` of the first line from index ``after`` matching ``pattern``;
        ``(None, None)`` when none came in time (or the launcher ended)."""
        import re
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for i in range(after, len(self.lines)):
                m = re.search(pattern, self.lines[i])
                if m:
                    return i, m
            if self.proc.poll() is not None and not self.reader.is_alive():
                return None, None
            time.sleep(0.05)
        return None, None

    def read_until(self, pattern, timeout_s):
        """The first match of ``pattern`` in the output, or None when none came in time."""
        return self.wait_line(pattern, timeout_s)[1]

    def pids(self) -> dict:
        """Each node's newest pid, from the launcher's start lines."""
        import re
        out = {}
        for line in list(self.lines):
            m = re.match(r"\[launch\] (?:re)?started (\w+) \(pid (\d+)\)", line)
            if m:
                out[m.group(1)] = int(m.group(2))
        return out

    def finish(self, timeout_s=30):
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(timeout=5)
        return self.proc.returncode

    def text(self) -> str:
        return "\n".join(self.lines)

    def digest(self, last: int = 15, warnings: int = 15) -> str:
        """What a failed test needs of the run's output: the launcher's own lines, and each
        node's first ``warnings`` warnings and errors and its ``last`` lines."""
        lines = list(self.lines)
        out = [x for x in lines if x.startswith("[launch]")]
        nodes = sorted({m.group(1) for x in lines if (m := re.match(r"\[(\w+)\] ", x))
                        and m.group(1) != "launch"})
        for name in nodes:
            own = [x for x in lines if x.startswith(f"[{name}] ")]
            bad = [x for x in own if "[WARN]" in x or "[ERROR]" in x or "Traceback" in x]
            out += [f"--- {name}: {len(bad)} warning(s) and error(s)", *bad[:warnings],
                    f"--- {name}: its last {min(last, len(own))} of {len(own)} lines",
                    *own[-last:]]
        return "\n".join(out)
