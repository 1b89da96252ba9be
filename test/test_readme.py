"""Every command the README and the docs pages show is run, as written, and gives what they say.

The shell blocks and the inline ``bellshadow ...`` / ``make ...`` commands are read from
README.md and docs/*.md themselves. Each must match one entry of :data:`CHECKS`: either it
runs here, in a scratch copy of the repository's configs (the cheap ones), or the named test
runs it as written (the graph runs, the workspace build, the example client: minutes each, run
once in the suite). A command that matches no entry fails the first test, so a command added
to a page cannot go unchecked. The README stays a short front door, and every relative link
between the pages resolves (file and anchor).
"""

from __future__ import annotations

import glob
import json
import os
import re
import shutil
import subprocess
import sys

import pytest
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = os.path.join(REPO, "README.md")
#: The pages whose commands are run: the README and every page of docs/.
PAGES = [README] + sorted(glob.glob(os.path.join(REPO, "docs", "*.md")))

#: (pattern a README command matches, where it is checked: "here" or a test file that runs
#: it, and a string that test file must contain: its invocation of the command).
CHECKS = [
    (r"^make run$", "conftest.py", '"launch", "default.yaml"'),
    (r"^make run CONFIG=config/walker_100\.yaml$", "here", ""),
    (r"^bellshadow launch config/link_graph\.yaml$", "here", ""),
    (r"^make test$", ".ci/run", "make test"),
    (r"^bellshadow config --defaults$", "here", ""),
    (r"^bellshadow config --json-schema$", "here", ""),
    (r"^bellshadow config --json-schema > config/bellshadow\.schema\.json$",
     "test_config_schema.py", '"--json-schema"'),
    (r"^bellshadow check( CONFIG\.yaml)?$", "here", ""),
    (r"^bellshadow launch( CONFIG\.yaml)?$", "conftest.py", '"launch"'),
    (r"^bellshadow launch --summary-json PATH$", "conftest.py", '"--summary-json"'),
    (r"^bellshadow launch CONFIG --namespace bs1$", "test_namespaces.py", '"--namespace"'),
    (r"^bellshadow params CONFIG \[--namespace NS\] \[-o FILE\]$", "test_parameters.py",
     '"params"'),
    (r"^bellshadow launch run\.yaml --shard [12]/2", "test_shards.py", "--shard"),
    (r"^--nodes link_emulator,bell_test,shadow$", "test_shards.py", "--nodes"),
    (r"^bellshadow bench [a-z_]+$", "here", ""),
    (r"^bellshadow bench NAME$", "here", ""),
    (r"^bellshadow replay( out/run_bag config/default\.yaml|$)", "here", ""),
    (r"^bellshadow reproduce", "here", ""),
    (r"^\.venv/bin/python examples/ground_station_client\.py", "test_ground_station_client.py",
     "ground_station_client.py"),
    # the workspace block: test_colcon_workspace reads that block from docs/workspace.md and
    # runs it
    (r"^(mkdir -p ws/src|source /opt/ros|rosdep install|pip install skyfield|colcon build|"
     r"pip install \"pydantic>=2\"|colcon test|"
     r"ros2 launch bellshadow_ros|ros2 run bellshadow_ros)", "test_colcon_workspace.py",
     '"docs", "workspace.md"'),
]


def readme_commands() -> list[str]:
    """Shell commands of the README and the docs pages: each line of their sh/bash blocks
    (continuations joined, comments and the side-by-side host columns split), and their inline
    `bellshadow ...` and `make ...` commands."""
    text = "\n".join(open(p, encoding="utf-8").read() for p in PAGES)
    out = []
    for block in re.findall(r"```(?:sh|bash)\n(.*?)```", text, re.S):
        for line in re.sub(r"\\\n\s*", " ", block).splitlines():
            for part in re.split(r"\s{4,}", line.strip()):     # two hosts side by side
                part = re.sub(r"\s+#.*$", "", part).strip()
                if part and not part.startswith("#"):
                    out.append(re.sub(r"\s+", " ", part))
    for m in re.findall(r"`((?:bellshadow|make) [^`]+)`", text):
        out.append(re.sub(r"\s+", " ", m).strip())
    return out


def check_of(cmd: str):
    for pattern, where, marker in CHECKS:
        if re.search(pattern, cmd):
            return where, marker
    return None


def test_every_readme_command_is_checked():
    cmds = readme_commands()
    assert len(cmds) > 15
    unchecked = [c for c in cmds if check_of(c) is None]
    assert not unchecked, f"README/docs commands no test runs: {unchecked}"
    # those run elsewhere: that test runs the same command
    for c in cmds:
        where, marker = check_of(c)
        if where == "here":
            continue
        path = os.path.join(REPO, where) if where.startswith(".") else \
            os.path.join(REPO, "test", where)
        assert marker in open(path, encoding="utf-8").read(), (c, where, marker)


#: The README is the front door: what it is, the two commands, what you see, a station of your
#: own, where to read on; the reference lives in docs/.
README_MAX_LINES = 200


def test_the_readme_is_a_short_front_door_that_links_every_page():
    lines = open(README, encoding="utf-8").read().splitlines()
    assert len(lines) <= README_MAX_LINES, len(lines)
    text = "\n".join(lines)
    for page in PAGES[1:]:
        assert f"(docs/{os.path.basename(page)})" in text, f"README does not link {page}"


def _without_code(text: str) -> str:
    """``text`` without its fenced code blocks and inline code (no links or headings there)."""
    text = re.sub(r"^```.*?^```[ \t]*$", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def github_anchors(text: str) -> set[str]:
    """The anchors GitHub gives a page's headings: lower case, punctuation other than ``-``
    and ``_`` dropped, spaces as ``-``; a repeated one gets ``-1``, ``-2``, ..."""
    seen: dict[str, int] = {}
    out = set()
    for title in re.findall(r"^#{1,6} +(.+?) *#*$", re.sub(r"^```.*?^```[ \t]*$", "", text,
                                                           flags=re.S | re.M), re.M):
        title = re.sub(r"`", "", title)
        slug = re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def test_every_relative_link_resolves():
    """Every relative Markdown link (and image) of README.md and docs/*.md names a file of the
    repository, and its ``#anchor``, if any, a heading of that page."""
    anchors, broken, n = {}, [], 0
    for page in PAGES:
        text = open(page, encoding="utf-8").read()
        for target in re.findall(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)",
                                 _without_code(text)):
            if re.match(r"[a-z]+:", target):              # http:, https:, mailto:
                continue
            n += 1
            path, _, anchor = target.partition("#")
            dest = os.path.normpath(os.path.join(os.path.dirname(page), path)) if path else page
            where = f"{os.path.relpath(page, REPO)}: ({target})"
            if not os.path.exists(dest):
                broken.append(f"{where}: no file {os.path.relpath(dest, REPO)}")
            elif anchor:
                if dest not in anchors:
                    anchors[dest] = github_anchors(open(dest, encoding="utf-8").read())
                if anchor not in anchors[dest]:
                    broken.append(f"{where}: no heading #{anchor}")
    assert n > len(PAGES), n
    assert not broken, "\n".join(broken)


@pytest.fixture
def scratch(tmp_path):
    """A scratch copy of the repository's configs, as a user's working directory."""
    shutil.copytree(os.path.join(REPO, "config"), tmp_path / "config")
    return tmp_path


def bellshadow(args, cwd, timeout=120):
    r = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", *args], cwd=cwd,
                       capture_output=True, text=True, timeout=timeout)
    return r.returncode, r.stdout, r.stderr


def test_config_commands_print_what_the_readme_says(scratch):
    code, out, err = bellshadow(["config", "--defaults"], scratch)
    assert code == 0, err
    # "every key with its default, description, unit and range (YAML)"
    d = yaml.safe_load(out)
    assert d["bell"]["t_acq_s"] == 1e-3 and d["time"]["time_scale"] == 1.0
    assert re.search(r"# acquisition window of one run \[s\]; number in 1e-06\.\.10\n +"
                     r"t_acq_s: 0\.001\n", out), out[:3000]
    code, out, err = bellshadow(["config", "--json-schema"], scratch)
    assert code == 0, err
    committed = open(os.path.join(REPO, "config", "bellshadow.schema.json")).read()
    assert json.loads(out) == json.loads(committed)


def test_check_lists_the_passes(scratch):
    """`bellshadow check CONFIG.yaml`: validates, summarises, lists each station's passes and
    each double downlink's common windows (README, "After bootstrap")."""
    code, out, err = bellshadow(["check", "config/default.yaml"], scratch)
    assert code == 0, err
    assert "config/default.yaml: ok" in out
    assert re.search(r"nyc: ring_00 rises .* culminates .* at \d+\.\d deg, sets", out), out
    assert "double downlinks, common windows" in out
    code, out, err = bellshadow(["check", "config/nope.yaml"], scratch)
    assert code == 2 and "nope.yaml" in err


def test_bench_names_its_benchmarks(scratch):
    """`bellshadow bench NAME`: every NAME the README names is a benchmark of bench/ (they
    print measured numbers and are not run here), and an unknown name lists them."""
    for c in readme_commands():
        if re.fullmatch(r"bellshadow bench [a-z_]+", c):
            assert os.path.exists(os.path.join(REPO, "bench", f"bench_{c.split()[-1]}.py")), c
    code, out, err = bellshadow(["bench", "nope"], scratch)
    assert code == 2
    names = sorted(f[6:-3] for f in os.listdir(os.path.join(REPO, "bench"))
                   if f.startswith("bench_") and f.endswith(".py"))
    assert f"known: {', '.join(names)}" in err


def test_replay_as_written_names_the_missing_bag(scratch):
    """The README's replay command, in a directory where no run has recorded a bag yet: a
    clear refusal naming the bag (test_rosbag.py replays a recorded one)."""
    code, out, err = bellshadow(["replay", "out/run_bag", "config/default.yaml",
                                 "--nodes", "bell_test,shadow,rerun_recorder",
                                 "--time-scale", "10"], scratch)
    assert code == 2, (out, err)
    assert "out/run_bag" in err, err


def test_reproduce_lists_every_figure(scratch):
    code, out, err = bellshadow(["reproduce", "--list"], scratch)
    assert code == 0, err
    from bellshadow_ros.repro import FIGURES
    assert [line.split()[0] for line in out.splitlines()] == list(FIGURES)
    code, out, err = bellshadow(["reproduce", "nope"], scratch)
    assert code == 2 and "unknown figure 'nope'" in err
    code, out, err = bellshadow(["reproduce", "3x3", "--jobs", "0"], scratch)
    assert code == 2 and "--jobs 0" in err, (code, err)


def test_the_other_shipped_configs_run_as_the_readme_shows(sim_paced_runs):
    """The README's other runs, `make run CONFIG=config/walker_100.yaml` and `bellshadow
    launch config/link_graph.yaml`, as written, each in a scratch copy of the repository
    (conftest: side by side, each in a network namespace of its own): the whole graph runs,
    ends by itself, and reports what it found and the recording it wrote."""
    for key in ("walker", "link_graph"):
        code, out, d = sim_paced_runs.result(key)
        assert code == 0, (key, out[-4000:])
        # one file, or (a run that outlasts recorder.rrd_part_s of wall time: a loaded
        # machine's walker run finishes its windows after the clock's end) its parts, each named
        assert "Run summary (" in out, (key, out[-3000:])
        one = re.findall(r"^Recording: (\S+\.rrd) \([\d.]+ MB\)$", out, re.M)
        parts = re.findall(r"^  (\S+\.rrd) \([\d.]+ MB\): complete$", out, re.M) \
            if "Recording of this run, in parts (recorder.rrd_part_s):" in out else []
        assert len(one) == 1 or len(parts) > 1, (key, out[-3000:])
        for path in one or parts:
            assert os.path.exists(path) and path.startswith(str(d)), (key, path)
        assert "[bootstrap] installing" not in out and "[bootstrap] building" not in out, \
            out[:3000]


def test_reproduce_all_quick_writes_every_figure(quick_reproduction, tmp_path):
    """`bellshadow reproduce all --quick --jobs 2` (run once for the session, conftest): every
    figure's PNG and JSON, an .rrd where a map is the view, its paper-vs-ours lines printed,
    the report written from them names every figure, and figures made one at a time write the
    same numbers as those made two at a time."""
    from bellshadow_ros.repro import FIGURES
    out = (quick_reproduction / "stdout.txt").read_text()
    for name in FIGURES:
        assert (quick_reproduction / f"{name}.png").stat().st_size > 10_000, name
        d = json.loads((quick_reproduction / f"{name}.json").read_text())
        assert d["quick"] and d["statements"] and d["params"]["wall_s"] > 0, name
        assert f"\n{name} (quick): " in out, name
    assert (quick_reproduction / "single_shadow.rrd").exists()
    assert "[agrees] paper: " in out and "[DIFFERS] paper: " in out
    code, text, err = bellshadow(["reproduce", "--report", "--out", str(quick_reproduction),
                                  "--report-path", str(quick_reproduction / "R.md")],
                                 quick_reproduction)
    assert code == 0, err
    report = (quick_reproduction / "R.md").read_text()
    assert "These are the `--quick` variants" in report
    for name in FIGURES:
        assert f"({name}.png)" in report or f"/{name}.png)" in report, name
    one_at_a_time = ["CHSHstds", "CHSHvEbit"]
    code, text, err = bellshadow(["reproduce", ",".join(one_at_a_time), "--quick", "--jobs", "1",
                                  "--out", str(tmp_path), "--no-progress"], tmp_path)
    assert code == 0, err
    for name in one_at_a_time:
        a, b = (json.loads((d / f"{name}.json").read_text())
                for d in (tmp_path, quick_reproduction))
        a["params"].pop("wall_s"), b["params"].pop("wall_s")
        assert a == b, name


def test_reproduce_one_figure_and_the_report_as_written(scratch):
    """The README's `bellshadow reproduce 3x3 --out out/reproduce` (full size) and
    `bellshadow reproduce --report --out out/reproduce` in a scratch directory."""
    code, out, err = bellshadow(["reproduce", "3x3", "--out", "out/reproduce", "--no-progress"],
                                scratch, timeout=300)
    assert code == 0, err
    d = json.loads((scratch / "out" / "reproduce" / "3x3.json").read_text())
    assert not d["quick"] and (scratch / "out" / "reproduce" / "3x3.png").exists()
    assert "3x3: " in out and "paper: " in out
    code, out, err = bellshadow(["reproduce", "--report", "--out", "out/reproduce"], scratch)
    assert code == 0, err
    report = (scratch / "REPRODUCTION.md").read_text()
    assert "(out/reproduce/3x3.png)" in report and "Not generated: " in report
