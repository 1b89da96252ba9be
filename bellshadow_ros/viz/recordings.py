"""The files a recording leaves and the report of them, after a run: each .rrd and its parts
with Rerun's footer or without (cut short), each rosbag2 bag closed or not, and how to open
them. No Rerun import: the files are read as bytes, the bags with `rosbags`.
"""

from __future__ import annotations

import glob
import os
import sys

from ..core.graph.supervision import how_it_ended

#: What Rerun writes last in an .rrd when it closes it (a recording cut short has none).
RRD_FOOTER = b"RRF2FOOT"


def has_display(environ=None) -> bool:
    """True where a native viewer can open: ``$DISPLAY`` or ``$WAYLAND_DISPLAY`` set."""
    env = os.environ if environ is None else environ
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def rrd_has_footer(path: str) -> bool:
    """True when the .rrd ends with Rerun's footer (written when the recorder closes it; a
    recorder killed before that leaves none)."""
    with open(path, "rb") as f:
        f.seek(max(0, os.path.getsize(path) - 64))
        return RRD_FOOTER in f.read()


def part_path(rrd_path: str, part: int) -> str:
    """``out/x.rrd`` -> ``out/x.part2.rrd`` for part 2 (part 1 is ``rrd_path`` itself)."""
    stem, ext = os.path.splitext(rrd_path)
    return rrd_path if part <= 1 else f"{stem}.part{part}{ext or '.rrd'}"


def rrd_parts(path: str) -> list:
    """``[(file, is_last)]``: a recording's .rrd and its later parts (:func:`part_path`:
    ``<stem>.part2.rrd``..., written when ``recorder.rrd_part_s`` passed), in order."""
    stem, ext = os.path.splitext(path)
    found = []
    for p in glob.glob(glob.escape(stem) + ".part*" + ext):
        number = p[len(stem) + len(".part"):len(p) - len(ext)]
        if number.isascii() and number.isdigit() and part_path(path, int(number)) == p:
            found.append((int(number), p))
    files = [path] + [p for _, p in sorted(found)]
    return [(f, i == len(files) - 1) for i, f in enumerate(files)]


def bag_problem(path: str) -> str | None:
    """Why the rosbag2 bag at ``path`` is not a finished one (read with `rosbags`, as its
    readers read it), or None when it is: a directory with ``metadata.yaml`` (written when the
    recorder closes the bag) whose MCAP files end with their summary and footer."""
    if not os.path.isdir(path):
        return "no bag (the directory does not exist)"
    if not os.path.isfile(os.path.join(path, "metadata.yaml")):
        return "no metadata.yaml: the bag was never closed"
    from rosbags.rosbag2 import Reader
    try:
        reader = Reader(path)
        reader.open()
        reader.close()
    except Exception as e:  # noqa: BLE001 - rosbags' ReaderError, a bad YAML, an OSError ...
        return f"unreadable: {type(e).__name__}: {e}"
    return None


def view_hint(viewer: str, paths: list) -> str:
    """How to open recordings: the native viewer where there is a display, else the web
    viewer served on loopback, and the ssh tunnel that reaches it from another machine."""
    files = " ".join(paths)
    if has_display():
        return f"Open {'it' if len(paths) == 1 else 'them'} with: {viewer} {files}"
    return (f"No display here: serve {'it' if len(paths) == 1 else 'them'} with\n"
            f"    {viewer} --serve-web --bind 127.0.0.1 {files}\n"
            "and open http://127.0.0.1:9090 in a browser on this machine, or from another "
            "one through\n    ssh -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876 THIS_HOST")


# ---------------------------------------------------------------------- the report

def _ended(run) -> str:
    return "still running" if run.returncode is None else how_it_ended(run.returncode)


def _rrd_line(run, path: str, last: bool, cut: list) -> str:
    """The line of one .rrd file of ``run``: complete, or (named in ``cut``) not finalised: a
    part closed when the next began, or the run's last (or only) file, cut short by the
    recorder's end."""
    size = f"{os.path.getsize(path) / 1e6:.1f} MB"
    if rrd_has_footer(path):
        state = ("complete" if not last or run.returncode == 0
                 else f"complete (recorder: {_ended(run)})")
    else:
        cut.append(path)
        if not last:
            state = "NOT FINALISED: no footer: see the rerun_recorder lines above"
        elif run.returncode == 0:
            state = ("NOT FINALISED: no footer although the recorder stopped cleanly: see its "
                     "lines above")
        else:
            state = f"CUT SHORT: the recorder died ({_ended(run)}) before writing the footer"
    return f"  {path} ({size}): {state}"


def _bag_lines(runs, started: float) -> tuple[list, list]:
    """``(lines, problems)``: each recorder run's bag (``recorder.bag_path``; a restarted
    recorder writes ``<bag_path>.1``, ...), finished or not (:func:`bag_problem`)."""
    lines, problems = [], []
    for run in runs:
        if not run.bag:
            continue
        problem = bag_problem(run.bag)
        if problem is None and os.path.getmtime(os.path.join(run.bag, "metadata.yaml")) < started:
            problem = "metadata.yaml is older than this run: not this run's bag"
        if problem is None:
            lines.append(f"  {run.bag}: complete")
            continue
        lines.append(f"  {run.bag}: NOT FINALISED ({problem}; recorder attempt {run.attempt}: "
                     f"{_ended(run)})")
        problems.append(run.bag)
    return lines, problems


def recordings_report(runs, started: float, rrd: bool = True) -> tuple[str, bool]:
    """What the recorder's runs (``core.graph.supervision.NodeRun``) left: ``(text, all
    finished)``. Each run has its own .rrd (a restarted recorder writes a new one), and its own
    bag with ``recorder.bag_path``. ``all finished`` is False when there is no recording, or one
    of them was not finalised: an .rrd without its footer (the recorder died, or was killed at
    the stop timeout), a bag without ``metadata.yaml`` or whose MCAP has no footer; the text
    names each. ``rrd``: False when the recorder saves no .rrd (``recorder.mode`` serve,
    connect...)."""
    viewer = os.path.join(os.path.dirname(sys.executable), "rerun")
    bag_lines, bad_bags = _bag_lines(runs, started)
    lines, paths, cut = [], [], []
    for run in runs if rrd else []:
        path = run.recording
        if not (path and os.path.exists(path) and os.path.getsize(path) > 0
                and os.path.getmtime(path) >= started):
            lines.append(f"  {path}: none (attempt {run.attempt}; see the rerun_recorder lines "
                         "above)")
            continue
        for path, last in rrd_parts(path):
            paths.append(path)
            lines.append(_rrd_line(run, path, last, cut))
    text = []
    if rrd and not paths:
        text = ["", "No recording: see the rerun_recorder lines above"] + lines
    elif rrd and len(paths) == 1 and not cut:
        text = ["", f"Recording: {paths[0]} ({os.path.getsize(paths[0]) / 1e6:.1f} MB)",
                view_hint(viewer, paths)]
    elif rrd:
        if len(runs) > 1:
            text = ["", f"Recordings of this run (rerun_recorder ran {len(runs)} times, one "
                        "recording each):"]
        else:
            text = ["", "Recording of this run, in parts (recorder.rrd_part_s):"]
        text += lines
        text.append(view_hint(viewer, paths))
        text.append("  (each run of the recorder is a recording of its own in the viewer; the "
                    "parts of one run open as one)")
        if cut:
            text += [
                "A recording cut short holds what was written until a few seconds before the "
                "recorder died.",
                f"The viewer and `rerun rrd print FILE` read it as it is (rerun: {viewer});",
                "`rerun rrd verify FILE` fails on the missing footer, and `rerun rrd merge FILE "
                "-o FIXED.rrd`",
                "writes a copy with one. In Python, rerun.chunk.RrdReader(FILE).stream() reads "
                "both; .store() needs the footer."]
    if bag_lines:
        text += ["", f"Bag{'s' if len(bag_lines) > 1 else ''} (recorder.bag_path):"] + bag_lines
        if bad_bags:
            text.append("A bag without metadata.yaml or its MCAP's footer was not closed: "
                        "rosbag2 readers (rosbags, ros2 bag, bellshadow replay) refuse it.")
    unfinished = len(cut) + len(bad_bags)
    if unfinished:
        text.append(f"{unfinished} file(s) of this run's recording were not finalised "
                    "(above): the launcher exits with code 1.")
    ok = not unfinished and (bool(paths) or not rrd) and (rrd or bool(bag_lines))
    return "\n".join(text), ok
