"""The house rules of docs/architecture.md, executable: ``core/`` imports without ROS, no core
module names ROS, Rerun, the messages or the rooms above it, no import circles anywhere in
``bellshadow_ros/``, every import between rooms one the doc's table allows, and no file grows past
450 lines (today's longer files capped where they are).
"""

import ast
import fnmatch
import importlib.metadata
import os
import re
import subprocess
import sys

from conftest import REPO

PACKAGE = os.path.join(REPO, "bellshadow_ros")
CORE = os.path.join(PACKAGE, "core")

# What core/ never imports: ROS, Rerun, the messages, and the rooms above it.
FORBIDDEN_IN_CORE = ("rclpy", "rerun", "bellshadow_msgs", "bellshadow_ros.nodes",
                     "bellshadow_ros.viz", "bellshadow_ros.launcher", "bellshadow_ros.cli")

MAX_LINES = 450
# Files over MAX_LINES today, each capped at its line count of the day it was listed: the list
# only shrinks (a listed file may not grow; split it and take it off the list).
LONG_FILES = {
}


def _sources(root):
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                yield os.path.join(folder, name)


def _module_name(path):
    rel = os.path.relpath(path, REPO)[:-3].split(os.sep)
    if rel[-1] == "__init__":
        rel = rel[:-1]
    return ".".join(rel)


def _imports(path):
    """(module, line) for every import in the file, at any depth (functions included), relative
    imports resolved; ``from pkg import name`` also yields ``pkg.name`` (a submodule, if it is
    one: the caller decides)."""
    name = _module_name(path)
    package = name if path.endswith("__init__.py") else name.rpartition(".")[0]
    with open(path, encoding="utf-8") as f:
        yield from _tree_imports(ast.parse(f.read(), filename=path), package)


def _tree_imports(tree, package):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            yield target, node.lineno
            for alias in node.names:
                yield f"{target}.{alias.name}", node.lineno


def _module_graph():
    """{module: {module it imports}} over bellshadow_ros/, edges only between its own modules.
    Importing a.b.c runs a and a.b first; a module's own enclosing packages are left out (they
    are already importing when it runs: not a circle)."""
    paths = {_module_name(p): p for p in _sources(PACKAGE)}
    graph = {}
    for name, path in paths.items():
        parts = name.split(".")
        own = {".".join(parts[:i]) for i in range(1, len(parts) + 1)}
        edges = set()
        for target, _ in _imports(path):
            # `import a.b.c` also runs a and a.b; `from a.b import c` runs a.b (and c if a module)
            parts = target.split(".")
            for i in range(1, len(parts) + 1):
                prefix = ".".join(parts[:i])
                if prefix in paths and prefix not in own:
                    edges.add(prefix)
        graph[name] = edges
    return graph


def _cycles(graph):
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def _ros_modules():
    """Top-level module names installed by the ROS wheels (distributions named ros-*)."""
    names = set()
    for dist in importlib.metadata.distributions():
        if not (dist.metadata["Name"] or "").lower().startswith(("ros-", "ros_")):
            continue
        for entry in dist.files or ():
            top = str(entry).split("/")[0]
            if top.endswith(".py"):
                names.add(top[:-3])
            elif "/" in str(entry) and str(entry).endswith(".py") and not top.startswith(".."):
                names.add(top)
    return names


BLOCKED_RUN = r"""
import importlib, importlib.abc, pkgutil, sys
BLOCKED = set(sys.argv[1].split(","))
sys.path[1:1] = sys.argv[2].split(",")   # run with -S: no .pth file (no ROS bootstrapper) ran

class NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.partition(".")[0]
        if top in BLOCKED or top.startswith("rosidl"):
            raise ImportError(f"{name} is blocked: core must import without ROS")
        return None

sys.meta_path.insert(0, NoRos())
for loaded in [m for m in sys.modules if m.partition(".")[0] in BLOCKED]:
    raise SystemExit(f"{loaded} was imported before the check started")
import bellshadow_ros.core as core
failed = []
names = ["bellshadow_ros.core", "bellshadow_ros.api"]
names += [m.name for m in pkgutil.walk_packages(core.__path__, "bellshadow_ros.core.")]
for name in names:
    try:
        importlib.import_module(name)
    except Exception as exc:
        failed.append(f"{name}: {type(exc).__name__}: {exc}")
print(len(names), "modules imported")
if failed:
    raise SystemExit("\n".join(failed))
"""


def test_core_imports_without_ros():
    blocked = _ros_modules() | {"rclpy", "rerun", "bellshadow_msgs"}
    assert "rclpy" in _ros_modules()   # the ROS wheels are found (else the block is empty)
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("ROS_", "AMENT_", "RMW_", "COLCON_", "CMAKE_PREFIX"))
           and k not in ("LD_LIBRARY_PATH", "PYTHONPATH")}
    paths = [REPO] + [p for p in sys.path if p.endswith("site-packages")]
    out = subprocess.run([sys.executable, "-S", "-c", BLOCKED_RUN, ",".join(sorted(blocked)),
                          ",".join(paths)],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "LD_LIBRARY_PATH" not in env
    count = int(out.stdout.split()[0])
    assert count == len([p for p in _sources(CORE)]) + 1   # every core module, and the api


def test_core_names_no_ros_rerun_messages_or_upper_rooms():
    found = []
    for path in _sources(CORE):
        for target, line in _imports(path):
            if any(target == f or target.startswith(f + ".") for f in FORBIDDEN_IN_CORE):
                found.append(f"{os.path.relpath(path, REPO)}:{line} imports {target}")
    assert not found, "\n".join(sorted(set(found)))


def test_the_walk_reads_imports_in_functions_and_resolves_relative_ones():
    tree = ast.parse("from . import a\n"
                     "def f():\n"
                     "    from ..graph.ephemeris import EphemerisModel\n"
                     "    import rclpy.node\n")
    found = {t for t, _ in _tree_imports(tree, "bellshadow_ros.core.config")}
    assert {"bellshadow_ros.core.config", "bellshadow_ros.core.config.a",
            "bellshadow_ros.core.graph.ephemeris", "rclpy.node"} <= found
    # and the graph has the edges of a real module (config/load.py imports its siblings)
    load = _module_graph()["bellshadow_ros.core.config.load"]
    assert "bellshadow_ros.core.config.crossref" in load


def test_no_import_cycles():
    cycles = _cycles(_module_graph())
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    assert _cycles(graph) == [["a", "b", "c"]]


def test_no_file_over_450_lines_but_the_shrinking_list():
    over, grown = [], []
    for path in _sources(PACKAGE):
        rel = os.path.relpath(path, PACKAGE).replace(os.sep, "/")
        with open(path, encoding="utf-8") as f:
            lines = sum(1 for _ in f)
        cap = LONG_FILES.get(rel)
        if cap is None and lines > MAX_LINES:
            over.append(f"{rel}: {lines} lines (at most {MAX_LINES})")
        elif cap is not None and lines > cap:
            grown.append(f"{rel}: {lines} lines, capped at {cap} (split it, do not grow it)")
    assert not over and not grown, "\n".join(over + grown)
    for rel in LONG_FILES:
        assert os.path.exists(os.path.join(PACKAGE, rel)), f"{rel} is gone: take it off the list"


def _rooms_table():
    """The rooms table of docs/architecture.md: ``[(members, names it may import)]``, bottom
    up. Column 1's backticked paths are the room (relative to bellshadow_ros/; a trailing / is
    a folder, ``*`` a wildcard); column 3's backticked names are the rooms it may import
    (``earth`` is ``core/earth/``; a name is its whole row; "everything above": every row
    before it)."""
    with open(os.path.join(REPO, "docs", "architecture.md"), encoding="utf-8") as f:
        text = f.read()
    section = text.split("## The rooms", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or cells[0] in ("room", "---") or set(cells[0]) <= {"-"}:
            continue
        members = re.findall(r"`([^`]+)`", cells[0])
        names = re.findall(r"`([^`]+)`", cells[2])
        names = [f"core/{n}/" if n in ("earth", "physics", "config", "graph", "shadow")
                 else n for n in names]
        rows.append((members, names, "everything above" in cells[2]))
    return rows


def _matches(rel, pattern):
    if pattern.endswith("/"):
        return rel.startswith(pattern)
    return fnmatch.fnmatch(rel, pattern) or rel.startswith(pattern.rstrip("/") + "/")


def test_the_architecture_table_is_the_imports():
    """Every import between two rooms of docs/architecture.md's table runs down the table to a
    room its row names (or the first row, which every room may import); every module with an
    import of the package is in a room; no node module imports another."""
    rows = _rooms_table()
    assert len(rows) >= 10 and rows[0][0][0] == "core/units.py", rows
    rel_of = {_module_name(p): os.path.relpath(p, PACKAGE).replace(os.sep, "/")
              for p in _sources(PACKAGE)}

    def row_of(module):
        rel = rel_of[module]
        found = [i for i, (members, _, _) in enumerate(rows)
                 if any(_matches(rel, m) for m in members)]
        return found[0] if found else None

    graph = _module_graph()
    wrong = []
    for module, targets in sorted(graph.items()):
        here = row_of(module)
        if here is None:
            if targets:
                wrong.append(f"{rel_of[module]} is in no room of the table but imports "
                             f"{sorted(targets)}")
            continue
        _, names, everything = rows[here]
        for target in sorted(targets):
            there = row_of(target)
            if there is None or there == here:
                if there == here and _matches(rel_of[module], "nodes/*_node.py") \
                        and _matches(rel_of[target], "nodes/*_node.py"):
                    wrong.append(f"{rel_of[module]} imports another node, {rel_of[target]}")
                continue
            named = any(_matches(m, n) for m in rows[there][0] for n in names)
            if there > here or not (there == 0 or everything or named):
                wrong.append(f"{rel_of[module]} ({rows[here][0][0]}) imports {rel_of[target]} "
                             f"({rows[there][0][0]}): not what the table says it may")
    assert not wrong, "\n".join(wrong)
