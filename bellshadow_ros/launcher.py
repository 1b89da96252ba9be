"""Start the graph's nodes as separate processes from one project YAML, as ``ros2 launch`` would.

Each node runs as ``python -m bellshadow_ros.nodes.<name>_node`` in its own session, with
``config_file`` set and (except the clock owner, ephemeris) ``use_sim_time``. Their output is
forwarded line by line behind ``[name]``. Ctrl-C (SIGINT) or SIGTERM stops them all; when one
node exits, the others are stopped and the launcher reports which node it was and its code.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

from .core.config import load_config
from .core.procs import die_with_parent

#: Nodes the launcher knows, by name: module under bellshadow_ros.nodes.
NODES = {
    "ephemeris": "ephemeris_node",
    "link_emulator": "link_emulator_node",
    "coincidence": "coincidence_node",
    "bell_test": "bell_test_node",
    "shadow": "shadow_node",
    "rerun_recorder": "rerun_recorder_node",
}
CLOCK_OWNER = "ephemeris"


def node_command(name: str, config_path: str, extra_params: dict | None = None) -> list[str]:
    """The command line that starts node ``name`` on ``config_path``."""
    if name not in NODES:
        raise ValueError(f"unknown node {name!r} (known: {', '.join(NODES)})")
    cmd = [sys.executable, "-m", f"bellshadow_ros.nodes.{NODES[name]}", "--ros-args",
           "-r", f"__node:={name}", "-p", f"config_file:={os.path.abspath(config_path)}"]
    if name != CLOCK_OWNER:
        cmd += ["-p", "use_sim_time:=true"]
    for key, value in (extra_params or {}).items():
        cmd += ["-p", f"{key}:={value}"]
    return cmd


def node_env(environ=None) -> dict:
    """The environment of a node process: this one's, with one BLAS thread per process unless
    set otherwise (the graph's parallelism is its processes; BLAS threads in each of them only
    oversubscribe the cores: a shadow snapshot measured 0.39 s with them, 0.30 s without)."""
    env = dict(os.environ if environ is None else environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when the launcher dies, even by SIGKILL (Linux)."""
    die_with_parent(signal.SIGTERM)


def _forward(name: str, stream, out) -> None:
    for line in iter(stream.readline, ""):
        out.write(f"[{name}] {line}" if line.endswith("\n") else f"[{name}] {line}\n")
        out.flush()
    stream.close()


def stop_processes(procs: dict, timeout_s: float = 5.0) -> None:
    """SIGINT every live process, then SIGTERM, then SIGKILL, each stage bounded in time."""
    for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        live = [p for p in procs.values() if p.poll() is None]
        if not live:
            return
        for p in live:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait_s
        for p in live:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass


def launch(config_path: str, nodes: list[str] | None = None, out=None,
           extra_params: dict | None = None) -> int:
    """Run the graph until a node exits or the launcher is interrupted; return an exit code.

    The code is 0 when the clock owner finished its sim duration or on Ctrl-C, else the exit
    code of the first node that died (1 if it died by a signal).
    """
    out = out or sys.stdout
    cfg = load_config(config_path)
    names = nodes or cfg["launch"]["nodes"]
    for n in names:
        if n not in NODES:
            raise ValueError(f"{cfg['_path']}: launch.nodes: unknown node {n!r} "
                             f"(known: {', '.join(NODES)})")
    procs: dict[str, subprocess.Popen] = {}
    threads = []
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    try:
        for n in names:
            p = subprocess.Popen(node_command(n, config_path, (extra_params or {}).get(n)),
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                 bufsize=1, start_new_session=True, env=node_env(),
                                 preexec_fn=_die_with_parent)
            procs[n] = p
            t = threading.Thread(target=_forward, args=(n, p.stdout, out), daemon=True)
            t.start()
            threads.append(t)
            out.write(f"[launch] started {n} (pid {p.pid})\n")
        out.flush()
        while not stop.is_set():
            dead = [(n, p.returncode) for n, p in procs.items() if p.poll() is not None]
            if dead:
                n, rc = dead[0]
                if n == CLOCK_OWNER and rc == 0:
                    out.write(f"[launch] {n} finished its sim duration: stopping the graph\n")
                else:
                    how = f"exit code {rc}" if rc >= 0 else f"signal {-rc}"
                    out.write(f"[launch] {n} died ({how}): stopping the graph\n")
                    code = rc if rc > 0 else 1
                break
            stop.wait(0.1)
        else:
            out.write("[launch] interrupted: stopping the graph\n")
    finally:
        stop_processes(procs)
        for t in threads:
            t.join(timeout=2.0)
        for s, h in old.items():
            signal.signal(s, h)
        out.flush()
    return code
