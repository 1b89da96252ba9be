"""Where the recording goes: spawn a viewer, connect to one, serve on 127.0.0.1, save .rrd.

``auto`` is ``spawn`` where there is a display ($DISPLAY or $WAYLAND_DISPLAY) and ``save`` +
``serve`` where there is none. Serving binds the gRPC server (in this process) and the web
viewer (a ``rerun --web-viewer`` child, which only hosts HTML/JS/Wasm) to 127.0.0.1 only; the
child dies with this process (PR_SET_PDEATHSIG) and is stopped by :meth:`Sinks.close`. A
spawned native viewer also listens on 127.0.0.1 only, and outlives the node. What the files
left hold (footer, parts) and where there is a display are :mod:`viz.recordings`'.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import threading
import urllib.parse
from dataclasses import dataclass, field

import rerun as rr
import rerun_bindings

from ..core.procs import die_with_parent
from .recordings import has_display, part_path, rrd_has_footer

LOOPBACK = "127.0.0.1"
#: How often the .rrd's own stream (save + serve) cuts its chunks, s. The file sink keeps an
#: index entry per chunk until the part is closed; fewer, larger chunks keep that small, and
#: nobody watches the file live (viewers watch the server's stream, cut at Rerun's 0.2 s).
FILE_FLUSH_TICK_S = 2.0
from ..core.config import RECORDER_MODES as MODES  # noqa: E402 - declared in the schema


def resolve_mode(mode: str, environ=None) -> list[str]:
    """The concrete sinks of a mode: a list of ``spawn``, ``connect``, ``serve``, ``save``."""
    if mode not in MODES:
        raise ValueError(f"recorder.mode: {mode!r} is not one of {', '.join(MODES)}")
    if mode == "auto":
        return ["spawn"] if has_display(environ) else ["save", "serve"]
    return [mode]


def rerun_cli() -> str:
    """Path of the ``rerun`` binary shipped with rerun-sdk (the binary itself, not the Python
    wrapper in bin/, so that stopping the child stops the server)."""
    try:
        import rerun_cli as pkg
        exe = os.path.join(os.path.dirname(pkg.__file__), "rerun")
        if os.access(exe, os.X_OK):
            return exe
    except ImportError:
        pass
    return shutil.which("rerun") or "rerun"


def _die_with_parent() -> None:
    # SIGKILL: the rerun CLI does not exit on SIGTERM in this mode.
    die_with_parent(signal.SIGKILL)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOOPBACK, 0))
        return s.getsockname()[1]


def check_port_free(port: int, what: str) -> None:
    """Raise ``OSError`` naming ``what`` if 127.0.0.1:``port`` cannot be bound (Rerun itself
    would only log the failure and carry on without the server)."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((LOOPBACK, int(port)))
        except OSError as e:
            raise OSError(f"{what}: cannot listen on {LOOPBACK}:{port}: {e.strerror}") from None


class Tee:
    """Log calls sent to several recording streams of one recording (the network sinks' and
    the file's, so that the file can be closed and continued in a new part on its own)."""

    def __init__(self, *recs):
        self.recs = recs

    def log(self, *args, **kwargs):
        for r in self.recs:
            r.log(*args, **kwargs)

    def set_time(self, *args, **kwargs):
        for r in self.recs:
            r.set_time(*args, **kwargs)

    def send_blueprint(self, *args, **kwargs):
        for r in self.recs:
            r.send_blueprint(*args, **kwargs)


def optimize_rrd(path: str, timeout_s: float = 300.0) -> tuple[int, int]:
    """Compact a closed .rrd in place (``rerun rrd optimize``: the same rows in fewer, larger
    chunks); ``(bytes before, bytes after)``. The original stays when the optimizer fails or
    its output has no footer (``RuntimeError`` naming the file)."""
    before = os.path.getsize(path)
    tmp = f"{path}.optimizing"
    try:
        r = subprocess.run([rerun_cli(), "rrd", "optimize", path, "-o", tmp],
                           capture_output=True, text=True, timeout=timeout_s)
        if r.returncode != 0 or not os.path.exists(tmp):
            raise RuntimeError(f"{path}: rerun rrd optimize failed ({r.returncode}): "
                               f"{r.stderr.strip()[-300:]}")
        if not rrd_has_footer(tmp):
            raise RuntimeError(f"{path}: the optimized copy has no footer; kept as written")
        os.replace(tmp, path)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"{path}: rerun rrd optimize took over {timeout_s:g} s; kept as "
                           "written") from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return before, os.path.getsize(path)


@dataclass
class Sinks:
    """An open recording and what it streams to. ``close()`` flushes and finalises the .rrd;
    :meth:`next_part` closes it and goes on in the next part."""

    rec: object                 # rr.RecordingStream, or a Tee of the network and file streams
    kinds: list
    streams: list = field(default_factory=list)   # every rr.RecordingStream, file's last
    file_rec: rr.RecordingStream | None = None
    blueprint: object = None
    application_id: str = "bellshadow"
    _blueprint_stream: object = None
    part: int = 1
    rrd_path: str | None = None
    grpc_url: str | None = None
    web_url: str | None = None
    children: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    optimize: bool = False      # compact each .rrd part once it is closed (optimize_rrd)
    optimized: list = field(default_factory=list)   # (path, bytes before, bytes after)
    optimize_problems: list = field(default_factory=list)
    _optimizing: list = field(default_factory=list)  # background threads of closed parts

    def describe(self) -> str:
        parts = []
        if self.rrd_path:
            parts.append(f"saving {self.rrd_path}")
        if self.web_url:
            parts.append(f"web viewer {self.web_url}")
        if self.grpc_url:
            parts.append(f"gRPC {self.grpc_url}")
        return ", ".join(parts) or ", ".join(self.kinds)

    def next_part(self) -> str | None:
        """Close the current .rrd (its footer written) and record on in the next part; the
        path of the new part (None without a file sink)."""
        if self.file_rec is None:
            return None
        self.part += 1
        path = part_path(self.rrd_path, self.part)
        self.file_rec.flush(timeout_sec=10.0)
        self.file_rec.set_sinks(rr.FileSink(path))
        self._send_blueprint(self.file_rec)
        if self.optimize:     # in the background: the recorder goes on recording
            t = threading.Thread(target=self._optimize, daemon=True,
                                 args=(part_path(self.rrd_path, self.part - 1),))
            t.start()
            self._optimizing.append(t)
        return path

    def _optimize(self, path: str) -> str | None:
        """:func:`optimize_rrd` of a closed part; the problem as text if it failed (also kept
        in ``optimize_problems``)."""
        try:
            before, after = optimize_rrd(path)
        except (RuntimeError, OSError) as e:
            self.optimize_problems.append(str(e))
            return str(e)
        self.optimized.append((path, before, after))
        return None

    def _send_blueprint(self, rec) -> None:
        """The blueprint into ``rec``'s sinks, active and default. Rerun's
        ``send_blueprint`` / ``default_blueprint`` make a blueprint stream of their own every
        time and keep it (about 1 MB each, measured: a run in .rrd parts grew by that per
        part), so one blueprint stream is made here and the blueprint logged into it again
        for each send (rerun-sdk 0.41's own steps, ``rerun.blueprint.api``)."""
        if self.blueprint is None:
            return
        if self._blueprint_stream is None:
            self._blueprint_stream = rr.RecordingStream._from_native(rerun_bindings.new_blueprint(
                application_id=self.application_id, make_default=False,
                make_thread_default=False, default_enabled=True))
        stream = self._blueprint_stream
        memory = stream.memory_recording()
        stream.set_time("blueprint", sequence=0)
        self.blueprint.to_blueprint()._log_to_stream(stream)
        rerun_bindings.send_blueprint(memory.storage, True, True, recording=rec.to_native())

    def close(self, timeout_s: float = 10.0) -> list[str]:
        """Flush everything, write the .rrd footer, close servers, stop the web-viewer child.

        Every step runs even if an earlier one fails; the failures are returned as text.
        """
        problems = []
        for rec in self.streams:
            for step in (lambda: rec.flush(timeout_sec=timeout_s),
                         lambda: rerun_bindings.finalize_deferred_sinks(
                             recording=rec.to_native()),
                         rec.disconnect):
                try:
                    step()
                except Exception as e:  # noqa: BLE001 - report, then go on closing
                    problems.append(f"{type(e).__name__}: {e}")
        for p in self.children:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=2)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=5)
        if self.optimize and self.rrd_path:
            for t in self._optimizing:
                t.join(timeout=300.0)
            if not problems:
                self._optimize(part_path(self.rrd_path, self.part))
            problems += self.optimize_problems
        return problems


def open_sinks(mode: str, *, rrd_path: str, connect_url: str, grpc_port: int, web_port: int,
               blueprint=None, application_id: str = "bellshadow",
               recording_id: str | None = None, batcher_config=None,
               server_memory_limit: str = "64MiB", optimize: bool = False) -> Sinks:
    """Create the recording and attach the sinks of ``mode`` (see :func:`resolve_mode`).

    ``server_memory_limit``: what the gRPC server (serve) holds for viewers that connect
    late (rerun's own default is 1 GiB, which a long run reaches; the process holds about
    twice the limit once it is full, then stays flat).  ``serve`` refuses busy
    ports (``OSError`` naming the key); ``auto`` takes free ones instead and says so in
    ``Sinks.notes`` (a leftover viewer must not stop ``make run``). ``optimize``: compact each
    .rrd part once it is closed (:func:`optimize_rrd`).
    """
    kinds = resolve_mode(mode)
    notes = []
    if "serve" in kinds:
        for key, port in (("recorder.grpc_port", grpc_port), ("recorder.web_port", web_port)):
            try:
                check_port_free(port, key)
            except OSError as e:
                if mode != "auto":
                    raise
                free = free_port()
                notes.append(f"{e}; using {free} instead")
                if key == "recorder.grpc_port":
                    grpc_port = free
                else:
                    web_port = free
    rec = rr.RecordingStream(application_id, recording_id=recording_id,
                             batcher_config=batcher_config)
    out = Sinks(rec=rec, kinds=kinds, notes=notes, streams=[rec], blueprint=blueprint,
                application_id=application_id, optimize=optimize)
    sinks = []
    if "save" in kinds:
        os.makedirs(os.path.dirname(os.path.abspath(rrd_path)), exist_ok=True)
        out.rrd_path = os.path.abspath(rrd_path)
        if kinds == ["save"]:
            sinks.append(rr.FileSink(rrd_path))
            out.file_rec = rec
        else:   # the file on a stream of its own (same recording): its parts close alone
            out.file_rec = rr.RecordingStream(
                application_id, recording_id=rec.get_recording_id(),
                batcher_config=batcher_config or rr.ChunkBatcherConfig(
                    flush_tick=FILE_FLUSH_TICK_S))
            out.file_rec.set_sinks(rr.FileSink(rrd_path))
            out._send_blueprint(out.file_rec)
            out.streams.append(out.file_rec)
            out.rec = Tee(rec, out.file_rec)
    if "serve" in kinds:
        server = rr.GrpcServerSink(bind_ip=LOOPBACK, port=int(grpc_port),
                                   server_memory_limit=server_memory_limit)
        sinks.append(server)
        out.grpc_url = f"rerun+http://{LOOPBACK}:{int(grpc_port)}/proxy"
    if "connect" in kinds:
        sinks.append(rr.GrpcSink(connect_url))
        out.grpc_url = connect_url
    if "spawn" in kinds:
        # A native viewer listening on 127.0.0.1 only (rr.spawn's binds 0.0.0.0), detached so
        # it stays open after the node stops; a viewer already on the port is reused.
        url = f"rerun+http://{LOOPBACK}:{int(grpc_port)}/proxy"
        if not has_display():
            notes.append("spawn: no $DISPLAY or $WAYLAND_DISPLAY, a native viewer cannot open "
                         "here (use mode auto, serve or save)")
        try:
            check_port_free(grpc_port, "recorder.grpc_port")
            subprocess.Popen([rerun_cli(), "--bind", LOOPBACK, "--port", str(int(grpc_port)),
                              "--expect-data-soon", "--hide-welcome-screen"],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
            notes.append(f"spawned a Rerun viewer on {url}")
        except OSError:
            notes.append(f"a viewer (or something) is already on {url}: connecting to it")
        sinks.append(rr.GrpcSink(url))
        out.grpc_url = url
    if sinks:
        rec.set_sinks(*sinks)
        out._send_blueprint(rec)
    if "serve" in kinds:
        cmd = [rerun_cli(), "--web-viewer", "--bind", LOOPBACK, "--web-viewer-port",
               str(int(web_port)), "--hide-welcome-screen", out.grpc_url]
        env = dict(os.environ, BROWSER="true")  # nothing to open; never a real browser
        out.children.append(subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                             stdout=subprocess.DEVNULL,
                                             stderr=subprocess.DEVNULL, env=env,
                                             preexec_fn=_die_with_parent))
        out.web_url = (f"http://{LOOPBACK}:{int(web_port)}/?url="
                       + urllib.parse.quote(out.grpc_url, safe=""))
    return out
