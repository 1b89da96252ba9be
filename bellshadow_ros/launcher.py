"""Start the graph's nodes as separate processes from one project YAML, as ``ros2 launch`` would,
and supervise them.

Each node runs as ``python -m bellshadow_ros.nodes.<name>_node`` in its own session, with
``config_file`` set and (except the clock owner, ephemeris) ``use_sim_time``. Their output is
forwarded line by line behind ``[name]``; the launcher's own lines start with ``[launch]``. Ctrl-C
(SIGINT) or SIGTERM stops them all, the producers first (:data:`PRODUCERS`: ephemeris,
link_emulator, coincidence), then, once they have exited (bounded), the consumers, so that the
recorder drains what they sent and has the emulators' final window tallies before it closes its
bag. At the run's end the producers first finish the windows due up to it and exit by
themselves (:data:`PRODUCERS_FINISH_S` at most).

When a node exits, its restart policy (``launch.restart``, ``launch.restart_overrides``,
``bellshadow launch --restart``) decides (:func:`decide`): ``on-failure`` (the default) restarts
it after a non-zero exit code or a signal, ``always`` after any exit, ``never`` stops the graph.
The clock owner's exit with 0 (its sim duration reached) always ends the graph, with code 0;
on a host without the clock owner, a node's exit 0 as it ended with the run (the clock
owner's announcement of its end, or /clock silent :data:`CLOCK_SILENCE_S`) does the same;
exit code 2 (configuration refused) always stops it: a restart would be refused the same way.
Restarts wait :class:`Backoff` (0.5 s, doubling up to 8 s); a node's 6th exit within 60 s stops
the graph. A restarted ephemeris resumes sim time where it stopped (:func:`resume_config`), a
restarted rerun_recorder records to a new file (:func:`recording_path`).
These decisions are ``core/graph/supervision.py``'s (tested there without processes); what
the recorder's runs left is reported by ``viz/recordings.py`` (``bellshadow launch`` prints it).

The nodes discover each other on this host only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
unless the environment sets the range (``SUBNET`` for several hosts) or ``ROS_LOCALHOST_ONLY``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass

import yaml

from .core.config import NODE_NAMES, load_config
from .core.graph.finish import DRAIN_S, FINISH_S
from .core.graph.supervision import (
    CLOCK_OWNER,
    EXIT_CONFIG_REFUSED,
    Backoff,
    NodeRun,
    clock_started_at,
    decide,
    how_it_ended,
    recording_path,
    restart_policies,
    resume_config,
)
from .core.procs import die_with_parent, hold_stop_signals, stop_processes
from .core.shard import SHARDED_NODES, SPLIT_AWARE_NODES, WHOLE, Shard, shard_node_name
from .nodes.common.names import RUN_END_MARK, namespace_args

#: Nodes the launcher knows, by name (the config schema's NODE_NAMES): module under
#: bellshadow_ros.nodes.
NODES = {name: f"{name}_node" for name in NODE_NAMES}
RECORDER = "rerun_recorder"
#: The nodes that make the graph's data: at a stop they go first, the rest (bell_test,
#: shadow, markers, rerun_recorder: what reads it) once they have exited.
PRODUCERS = ("ephemeris", "link_emulator", "coincidence")
#: Wall seconds the recorder has after SIGINT to finish its files (drain and close the bag,
#: write the summary, close and compact the .rrd) before SIGTERM: on a loaded machine that
#: takes longer than a node's 5 s.
RECORDER_FINISH_S = 30.0
#: Wall seconds the link emulator has after SIGINT: its readers acknowledge the final window
#: tally and the windows sent (link_emulator_node.TALLY_ACK_S, WINDOWS_ACK_S, from the same
#: moment; each wait ends as soon as every reader has them).
EMULATOR_FINISH_S = 24.0
#: Wall seconds the producers have at the run's end to finish its windows and exit; bell_test
#: has after SIGINT to take what they sent (DRAIN_S) and have its tests acknowledged.
PRODUCERS_FINISH_S, CONSUMER_FINISH_S = FINISH_S + EMULATOR_FINISH_S, DRAIN_S + 6.0
#: What the clock owner logs right after its sim clock starts (ephemeris_node.py).
SIM_START_MARK = "sim start "
#: On a host without the clock owner, each node ends with the run (nodes/common/run.py
#: RunEnd): when the clock owner announces the end on ``run_end``, or when /clock has been
#: silent this many wall seconds after it had run (the clock owner stopped or lost; above the
#: longest restart back-off, 8 s, and a restarted clock owner's start-up).
CLOCK_SILENCE_S = 20.0


#: A ROS 2 namespace: tokens of letters, digits and underscores (not starting with a digit).
NAMESPACE = re.compile(r"^/?([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*/?$")


def check_namespace(namespace: str) -> str:
    """``namespace`` fully qualified (``bs1`` -> ``/bs1``; empty -> ``/``), or ``ValueError``
    naming what is wrong with it."""
    if namespace in ("", "/"):
        return "/"
    if not NAMESPACE.match(namespace):
        raise ValueError(f"--namespace {namespace[:100]!r}: not a ROS namespace (tokens of "
                         "letters, digits and _, separated by /, none starting with a digit)")
    return "/" + namespace.strip("/")


def node_command(name: str, config_path: str, extra_params: dict | None = None,
                 namespace: str = "/", shard: Shard = WHOLE) -> list[str]:
    """The command line that starts node ``name`` on ``config_path`` in ``namespace``; a node
    of :data:`SHARDED_NODES` runs as ``shard`` of its kind (``<name>_shard<k>of<N>``), one of
    :data:`SPLIT_AWARE_NODES` under its own name, both told ``shard``."""
    if name not in NODES:
        raise ValueError(f"unknown node {name!r} (known: {', '.join(NODES)})")
    ros_name = shard_node_name(name, shard) if name in SHARDED_NODES else name
    if (name in SHARDED_NODES or name in SPLIT_AWARE_NODES) and not shard.whole:
        extra_params = dict(extra_params or {}, shard=str(shard))
    cmd = [sys.executable, "-m", f"bellshadow_ros.nodes.{NODES[name]}", "--ros-args",
           "-r", f"__node:={ros_name}", *namespace_args(namespace),
           "-p", f"config_file:={os.path.abspath(config_path)}"]
    if name != CLOCK_OWNER:
        cmd += ["-p", "use_sim_time:=true"]
    for key, value in (extra_params or {}).items():
        cmd += ["-p", f"{key}:={value}"]
    return cmd


def discovery_range(environ=None) -> tuple[str, str]:
    """``(range, why)``: the ROS discovery range the nodes get and where it comes from."""
    env = os.environ if environ is None else environ
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        return env["ROS_AUTOMATIC_DISCOVERY_RANGE"], "ROS_AUTOMATIC_DISCOVERY_RANGE is set"
    if env.get("ROS_LOCALHOST_ONLY"):
        value = env["ROS_LOCALHOST_ONLY"]
        return ("LOCALHOST" if value == "1" else "SUBNET"), f"ROS_LOCALHOST_ONLY={value} is set"
    return "LOCALHOST", "the launcher's default"


def node_env(environ=None) -> dict:
    """The environment of a node process: this one's, with one BLAS thread per process unless
    set otherwise (the graph's parallelism is its processes; BLAS threads in each of them only
    oversubscribe the cores: a shadow snapshot measured 0.39 s with them, 0.30 s without), and
    discovery on this host only unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` or
    ``ROS_LOCALHOST_ONLY`` is set (a graph on several hosts sets the range to SUBNET)."""
    env = dict(os.environ if environ is None else environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    if not env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") and not env.get("ROS_LOCALHOST_ONLY"):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def _node_preexec() -> None:
    """In the child before exec: get SIGTERM when the launcher dies, even by SIGKILL (Linux),
    and hold the stop signals until the node can take them (``core.procs.quiet_start``)."""
    die_with_parent(signal.SIGTERM)
    hold_stop_signals()


# ---------------------------------------------------------------------- the supervisor

@dataclass
class _Node:
    name: str
    policy: str
    backoff: Backoff
    proc: subprocess.Popen | None = None
    run: NodeRun | None = None
    thread: threading.Thread | None = None
    attempt: int = 0
    restart_at: float | None = None     # monotonic time of a pending restart
    delay_s: float = 0.0
    offset_s: int = 0                   # clock owner: whole sim s after start_utc it began at


class _Supervisor:
    def __init__(self, config_path, cfg, names, out, extra_params, policies, runs, backoff,
                 namespace="/", shard=WHOLE):
        self.config_path = config_path
        self.namespace = namespace
        self.shard = shard
        self.cfg = cfg
        self.out = out
        self.extra = {n: dict(p) for n, p in (extra_params or {}).items()}
        self.runs = runs if runs is not None else []
        self.nodes = {n: _Node(n, policies[n], backoff()) for n in names}
        self.env = node_env()
        self.tmpdir = None
        clock = self.extra.get(CLOCK_OWNER, {})
        self.time_scale = float(clock.get("time.time_scale", cfg["time"]["time_scale"]))
        self.duration_s = float(clock.get("time.duration_s", cfg["time"]["duration_s"]))
        rec = self.extra.get(RECORDER, {})
        self.rrd_base = str(rec.get("recorder.rrd_path", cfg["recorder"]["rrd_path"]))

    def say(self, text: str) -> None:
        self.out.write(f"[launch] {text}\n")
        self.out.flush()

    # -------------------------------------------------------------- one start
    def _forward(self, run: NodeRun, stream) -> None:
        for line in iter(stream.readline, ""):
            if run.run_ended is None and RUN_END_MARK in line:
                run.run_ended = line.split(RUN_END_MARK, 1)[1].strip().removesuffix(
                    ": stopping")
            if run.name == CLOCK_OWNER and run.clock_started_at is None \
                    and SIM_START_MARK in line:
                run.clock_started_at = clock_started_at(line, time.monotonic(), time.time())
            self.out.write(f"[{run.name}] {line}" if line.endswith("\n")
                           else f"[{run.name}] {line}\n")
            self.out.flush()
        run.output_closed_at = time.monotonic()
        stream.close()

    def _resume_offset(self, node: _Node, run: NodeRun, ended: float) -> int:
        """Whole sim seconds after start_utc at which a restarted clock owner begins: the next
        second after the sim time the dead one could have reached: the wall time from the start of
        its clock (the Unix time its "sim start" line gives) to its death, times the time scale:
        sim time jumps forward (a geometry gap the link nodes log once, longer when the dead one
        had held sim time back) rather than back."""
        if run.clock_started_at is None:     # died before its clock started: same start again
            return node.offset_s
        reached = node.offset_s + (ended - run.clock_started_at) * self.time_scale
        return int(math.floor(reached)) + 1

    def start(self, node: _Node) -> None:
        params = dict(self.extra.get(node.name, {}))
        config_path = self.config_path
        if CLOCK_OWNER not in self.nodes:    # it runs elsewhere: end with its run
            params.setdefault("clock_silence_s", CLOCK_SILENCE_S)
        note = ""
        if node.name == CLOCK_OWNER and node.attempt > 0:
            config_path = self._write_resume_config(node)
            if self.duration_s > 0:
                params["time.duration_s"] = max(self.duration_s - node.offset_s, 1e-3)
            left = (f", {params['time.duration_s']:g} s of its duration left"
                    if self.duration_s > 0 else "")
            note = f": sim time resumes at +{node.offset_s} s{left}"
        recording = bag_dir = None
        if node.name == RECORDER:
            recording = recording_path(self.rrd_base, node.attempt)
            bag = self.extra.get(RECORDER, {}).get("recorder.bag_path",
                                                   self.cfg["recorder"]["bag_path"])
            if bag:
                bag_dir = os.path.abspath(bag)
            if node.attempt > 0:
                params["recorder.rrd_path"] = recording
                note = f": a new recording {recording}"
                if bag:
                    bag_dir = params["recorder.bag_path"] = f"{bag_dir}.{node.attempt}"
                    note += f" and a new bag {bag_dir}"
        node.attempt += 1
        proc = subprocess.Popen(node_command(node.name, config_path, params, self.namespace,
                                             self.shard),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                bufsize=1, start_new_session=True, env=self.env,
                                preexec_fn=_node_preexec)
        node.proc = proc
        node.restart_at = None
        node.run = NodeRun(node.name, node.attempt, proc.pid, time.time(), params, recording,
                           bag_dir)
        self.runs.append(node.run)
        node.thread = threading.Thread(target=self._forward, args=(node.run, proc.stdout),
                                       daemon=True)
        node.thread.start()
        if node.attempt == 1:
            self.say(f"started {node.name} (pid {proc.pid}), attempt 1, restart policy "
                     f"{node.policy}")
        else:
            self.say(f"restarted {node.name} (pid {proc.pid}), attempt {node.attempt}, after "
                     f"{node.delay_s:g} s{note}")

    def _write_resume_config(self, node: _Node) -> str:
        if self.tmpdir is None:
            self.tmpdir = tempfile.mkdtemp(prefix="bellshadow-launch-")
        path = os.path.join(self.tmpdir, f"{CLOCK_OWNER}-attempt-{node.attempt + 1}.yaml")
        with open(path, "w", encoding="utf-8") as f:
            f.write(f"# {CLOCK_OWNER} restarted by bellshadow launch from "
                    f"{self.cfg['_path']}\n")
            yaml.safe_dump(resume_config(self.cfg, node.offset_s), f, sort_keys=False)
        return path

    # -------------------------------------------------------------- one exit
    def on_exit(self, node: _Node, rc: int) -> int | None:
        """Handle node's exit; None to go on, else the launcher's exit code."""
        now = time.monotonic()
        run = node.run
        node.thread.join(timeout=0.5)        # its last lines, and when its output closed
        closed = run.output_closed_at
        ended = min(now, closed) if closed is not None else now
        run.returncode, run.ended = rc, time.time()
        node.proc = None
        who = f"pid {run.pid}, attempt {run.attempt}"
        what = decide(node.policy, node.name, rc)
        if what == "finished":
            self.say(f"{node.name} finished its sim duration: stopping the graph ({who})")
            return 0
        if rc == 0 and run.run_ended is not None:      # a host without the clock owner
            self.say(f"{node.name} ended with the run ({RUN_END_MARK} {run.run_ended}): "
                     f"stopping the graph ({who})")
            return 0
        verb = "exited" if rc == 0 else "died"
        head = f"{node.name} {verb} ({how_it_ended(rc)})"
        code = rc if rc > 0 else 1
        if what == "stop":
            if rc == EXIT_CONFIG_REFUSED:
                why = "its configuration was refused (a restart would be refused too)"
            elif node.policy == "on-failure" and rc == 0:
                why = "restart policy on-failure restarts failures only"
            else:
                why = f"restart policy {node.policy}"
            self.say(f"{head}: stopping the graph ({who}; {why})")
            return code
        delay = node.backoff.restart(now)
        if delay is None:
            b = node.backoff
            self.say(f"{head}: stopping the graph ({who}; it was restarted {b.limit} times in "
                     f"the last {b.window_s:g} s, the limit)")
            return code
        if node.name == CLOCK_OWNER:
            node.offset_s = self._resume_offset(node, run, ended)
        node.delay_s = delay
        node.restart_at = now + delay
        b = node.backoff
        self.say(f"{head}: restarting it in {delay:g} s ({who}; restart {b.recent(now)} of at "
                 f"most {b.limit} in {b.window_s:g} s)")
        return None

    # -------------------------------------------------------------- the whole run
    def run(self, stop: threading.Event, stopped_by: list) -> int:
        rng, why = discovery_range()
        hint = ("; set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET for nodes on several hosts"
                if rng == "LOCALHOST" else "")
        self.say(f"ROS discovery range {rng} ({why}){hint}")
        for node in self.nodes.values():
            self.start(node)
        while not stop.is_set():
            now = time.monotonic()
            for node in self.nodes.values():
                if node.proc is not None:
                    rc = node.proc.poll()
                    if rc is not None:
                        code = self.on_exit(node, rc)
                        if code == 0:                 # the run ended: its last windows
                            self._await_producers(stop)
                        if code is not None:
                            return code
                elif node.restart_at is not None and now >= node.restart_at:
                    self.start(node)
            stop.wait(0.1)
        sig = f" ({signal.Signals(stopped_by[0]).name})" if stopped_by else ""
        self.say(f"interrupted: stopping the graph{sig}")
        return 0

    def _await_producers(self, stop: threading.Event) -> None:
        """Wait (PRODUCERS_FINISH_S, or until interrupted) for the producers to exit."""
        left = {n.name: n for n in self.nodes.values()
                if n.name in PRODUCERS and n.proc is not None and n.proc.poll() is None}
        if left:
            self.say(f"the run ended: {', '.join(left)} finish the windows due up to its end "
                     f"(at most {PRODUCERS_FINISH_S:g} s)")
        t0 = time.monotonic()
        while left and not stop.is_set() and time.monotonic() - t0 < PRODUCERS_FINISH_S:
            for name, node in list(left.items()):
                rc = node.proc.poll()
                if rc is not None:
                    del left[name]
                    self.say(f"{name} finished ({how_it_ended(rc)}), {time.monotonic() - t0:.1f} s")
            stop.wait(0.1)
        if left:
            self.say(f"{', '.join(left)} still running: stopping them")

    def shutdown(self) -> None:
        live = {n.name: n.proc for n in self.nodes.values() if n.proc is not None}
        t0 = time.monotonic()
        # producers first (each stage of stop_processes bounded: a stuck one is killed), then
        # the consumers, which take what the producers sent before they end
        stop_processes({k: p for k, p in live.items() if k in PRODUCERS},
                       finish_s={"link_emulator": EMULATOR_FINISH_S})
        stop_processes({k: p for k, p in live.items() if k not in PRODUCERS},
                       finish_s={RECORDER: RECORDER_FINISH_S, "bell_test": CONSUMER_FINISH_S})
        for node in self.nodes.values():
            if node.thread is not None:
                node.thread.join(timeout=2.0)
        ends = []
        for name, proc in live.items():
            node = self.nodes[name]
            rc = proc.poll()
            if node.run is not None and node.run.returncode is None:
                node.run.returncode, node.run.ended = rc, time.time()
            ends.append(f"{name} {how_it_ended(rc) if rc is not None else 'still running'}")
        if ends:
            self.say(f"stopped in {time.monotonic() - t0:.1f} s: {', '.join(ends)}")
        if self.tmpdir is not None:
            shutil.rmtree(self.tmpdir, ignore_errors=True)


def launch(config_path: str, nodes: list[str] | None = None, out=None,
           extra_params: dict | None = None, restart: str | None = None,
           runs: list | None = None, backoff=Backoff, namespace: str = "/",
           shard: str | None = None) -> int:
    """Run the graph until it ends or the launcher is interrupted; return an exit code.

    The code is 0 when the clock owner finished its sim duration or on Ctrl-C/SIGTERM, else
    the exit code of the node that stopped the graph (1 if it died by a signal or exited 0).
    ``restart``: one policy for every node (else the config's). ``runs``: a list that gets a
    :class:`NodeRun` per process started (the recordings, how each ended). ``backoff``: makes
    each node's :class:`Backoff`. ``namespace``: the nodes' namespace, with their topics,
    services and sim clock in it (two graphs in two namespaces share a domain). ``shard``:
    ``k/N`` (default: the config's ``shard``): the link_emulator, coincidence, bell_test and
    shadow started here own shard k of N of the satellites (``core/shard.py``); the other
    shards run elsewhere (another host, another launch) on the same domain and namespace.
    """
    out = out or sys.stdout
    cfg = load_config(config_path)
    names = nodes or cfg["launch"]["nodes"]
    for n in names:
        if n not in NODES:
            raise ValueError(f"{cfg['_path']}: launch.nodes: unknown node {n!r} "
                             f"(known: {', '.join(NODES)})")
    policies = restart_policies(cfg, names, restart)
    namespace = check_namespace(namespace)
    share = cfg["shard"] if shard is None else Shard.parse(shard, "--shard")
    sup = _Supervisor(config_path, cfg, names, out, extra_params, policies, runs, backoff,
                      namespace, share)
    sharded = [n for n in names if n in SHARDED_NODES]
    if not share.whole and sharded:
        sup.say(f"shard {share}: {', '.join(shard_node_name(n, share) for n in sharded)} own "
                f"satellites {share.index}, {share.index + share.count}, ... of the "
                "constellation; the other shards must run on this domain and namespace")
    if CLOCK_OWNER not in names:
        sup.say(f"no {CLOCK_OWNER} here: the nodes end with the run (when the clock owner "
                f"announces its end, or when /clock has been silent {CLOCK_SILENCE_S:g} s "
                "after it had run)")
    if namespace != "/":
        sup.say(f"namespace {namespace}: topics, services and the sim clock under it "
                f"({namespace}/bell_tests, {namespace}/clock, ...)")
    stop = threading.Event()
    stopped_by = []

    def on_signal(signum, frame):
        stopped_by.append(signum)
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    try:
        code = sup.run(stop, stopped_by)
    finally:
        sup.shutdown()
        for s, h in old.items():
            signal.signal(s, h)
        out.flush()
    return code
