"""Property-based fuzzing of the configuration loader and the TLE parser (hypothesis).

Whatever the file holds -- documents built from the schema's own keys and values mixed with
random ones, YAML-ish token soup, random bytes, corrupted TLE files -- ``load_config`` either
returns a dict or raises ConfigError, and ``load_tle_file`` returns satellites or raises
OrbitError, with one short line that starts with the file's path: never another exception,
never a hang. Example budgets are fixed and the runs derandomized, so the file takes the same
few seconds every time.
"""

import math
import subprocess
import sys
from typing import get_origin

import pytest
import yaml
from conftest import REPO
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from bellshadow_ros.core.config import Config, ConfigError, load_config
from bellshadow_ros.core.earth.orbits import OrbitError, load_tle_file
from bellshadow_ros.core.fields import choices_of, item_model, unwrap, value_range

# no deadline: a pass/fail test asserts behaviour, never time (a loaded machine made the 3 s
# per-example deadline fail an example that passes)
SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
#: Longest message, not counting the test directory's path wherever it appears in it.
MAX_MESSAGE = 300

ISS = ["ISS (ZARYA)",
       "1 25544U 98067A   18135.61844383  .00002728  00000-0  48567-4 0  9998",
       "2 25544  51.6402 181.0633 0004018  88.8954  22.2246 15.54059185113452"]
FLOCK = ["FLOCK 2E-1",
         "1 41483U 98067JD  18135.38689952  .00096183  14684-4  28212-3 0  9990",
         "2 41483  51.6270 103.3896 0004826  61.7810 298.3684 15.92672255114129"]


def _names(model, out):
    for name, field in model.model_fields.items():
        out.add(name)
        sub = item_model(field.annotation)
        if sub is not None:
            _names(sub, out)
    return out


NAMES = sorted(_names(Config, set()))
WORDS = ["2026-06-21T00:00:00Z", "1969-12-31T23:59:59Z", "2038-01-19T03:14:08Z", "noon",
         "polar_ring", "walker_delta", "nyc", "boston", "paris", "nyc:boston", "nyc:paris",
         "nyc:nyc", "ring", "ring_00", "ring_01", "ring_00__nyc", "ring_00__nyc__boston",
         "ring_09__nyc", "ring_00__paris", "norad_25544", "iss_zarya", "ephemeris", "shadow",
         "shadows", "subsatellite", "latlon", "equal_area", "/dev/zero", "/dev/urandom", ".",
         "sample.tle", "sat-a", "a b", "", "1.0e7", "out", "x" * 3000, "\x00", "\u2028", "é",
         "{x}", "*a", "&a"]
huge_ints = st.integers(min_value=-10**420, max_value=10**420)
scalars = st.one_of(st.none(), st.booleans(), st.integers(), huge_ints,
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                    st.sampled_from(WORDS), st.sampled_from([0.05, 0.09, 0.1, 0.7, 1.0, 1e-3]))
names = st.one_of(st.sampled_from(NAMES), st.sampled_from(NAMES), st.text(max_size=8))
odd_keys = st.one_of(st.integers(-3, 3), huge_ints, st.none(), st.booleans(),
                     st.floats(allow_nan=False))
anything = st.recursive(scalars, lambda kids: st.one_of(
    st.lists(kids, max_size=4), st.dictionaries(names, kids, max_size=4)), max_leaves=12)


def _mostly(strategy):
    """``strategy`` three times in four, else anything."""
    return st.one_of(strategy, strategy, strategy, anything)


def _leaf(annotation, metadata):
    """Values of a leaf key's own kind (so documents get past the schema), or anything."""
    base, _ = unwrap(annotation)
    choices = choices_of(annotation)
    if get_origin(base) is list:
        item = st.sampled_from(choices) if choices else st.sampled_from(WORDS)
        return _mostly(st.lists(item, max_size=3))
    if choices:
        return _mostly(st.sampled_from(choices))
    if base is bool:
        return _mostly(st.booleans())
    if base in (int, float):
        lo, hi = value_range(annotation, metadata)
        lo = -1e9 if lo is None else lo
        hi = 1e9 if hi is None else hi
        ranged = st.floats(lo, hi) if base is float else st.integers(math.ceil(lo), int(hi))
        return _mostly(ranged)
    return _mostly(st.sampled_from(WORDS))


def documents(model, depth=0):
    """Mappings of ``model``'s keys (sections recursively), sometimes with unknown keys."""
    optional = {}
    for name, field in model.model_fields.items():
        sub = item_model(field.annotation)
        if sub is None:
            optional[name] = _leaf(field.annotation, field.metadata)
        elif get_origin(unwrap(field.annotation)[0]) is list:
            optional[name] = _mostly(st.lists(documents(sub, depth + 1), max_size=3))
        else:
            optional[name] = _mostly(documents(sub, depth + 1))
    known = st.fixed_dictionaries({}, optional=optional)
    extra_keys = st.one_of(names, odd_keys) if depth in (0, 2) else names
    extra = st.dictionaries(extra_keys, anything, max_size=2)
    return st.one_of(known, known, known, known, st.builds(lambda a, b: {**a, **b}, known, extra))


YAML_TOKENS = ["a:", "time:", "seed:", "constellation:", " ", "  ", "\n", "- ", "[", "]", "{",
               "}", ", ", "&x ", "*x", "!!int ", "!!timestamp ", "!!binary ", "!!set ", "? ",
               ": ", "'", '"', "# c", "---\n", "...\n", "1e400", "0x", "9" * 60, "\t", "|\n",
               ">\n", "%YAML 1.1\n", "\ufeff", "<<: ", "null", "~", ".nan", "2026-02-30",
               "start_utc: ", "tle_files: [/dev/zero]", "\\", "\x00", "\x85", "\u2028"]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def refusal_is_well_formed(message: str, path: str, workdir) -> None:
    assert message.startswith(path + ":"), message
    assert "\n" not in message and "\r" not in message, message
    assert len(message.replace(str(workdir), "")) <= MAX_MESSAGE, message


def loads_or_refuses(path: str, workdir):
    try:
        cfg = load_config(path)
    except ConfigError as e:
        refusal_is_well_formed(str(e), path, workdir)
        return None
    assert isinstance(cfg, dict)
    return cfg


@settings(max_examples=1000, **SETTINGS)
@given(doc=st.one_of(documents(Config), anything))
def test_documents_of_schema_keys_load_or_are_refused(workdir, doc):
    path = workdir / "doc.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=10**6))
    loads_or_refuses(str(path), workdir)


@settings(max_examples=600, **SETTINGS)
@given(tokens=st.lists(st.sampled_from(YAML_TOKENS), max_size=40),
       repeat=st.sampled_from([1, 1, 1, 9, 1000]))
def test_yaml_token_soup_loads_or_is_refused(workdir, tokens, repeat):
    path = workdir / "soup.yaml"
    path.write_text("".join(tokens) * repeat, encoding="utf-8")
    loads_or_refuses(str(path), workdir)


@settings(max_examples=400, **SETTINGS)
@given(data=st.one_of(st.binary(max_size=3000),
                      st.builds(lambda a, b: a + b, st.just(b"time:\n  start_utc: "),
                                st.binary(max_size=64))))
def test_random_bytes_load_or_are_refused(workdir, data):
    path = workdir / "bytes.yaml"
    path.write_bytes(data)
    loads_or_refuses(str(path), workdir)


def _corrupt(lines, ops):
    lines = list(lines)
    for op, at, char in ops:
        if not lines:
            break
        k = at % len(lines)
        line = lines[k]
        col = at % (len(line) + 1)
        if op == "set":
            lines[k] = line[:col] + char + line[col + 1:]
        elif op == "insert":
            lines[k] = line[:col] + char + line[col:]
        elif op == "cut":
            lines[k] = line[:col]
        elif op == "drop":
            del lines[k]
        elif op == "dup":
            lines.insert(k, line)
        elif op == "grow":
            lines[k] = line + char * 5000
        elif op == "name":
            lines.insert(k, char * (at % 100))
    return lines


tle_ops = st.lists(st.tuples(
    st.sampled_from(["set", "set", "set", "insert", "cut", "drop", "dup", "grow", "name"]),
    st.integers(0, 10**4),
    st.one_of(st.sampled_from(list("0123456789 .-+ABU")), st.characters())), max_size=6)


@settings(max_examples=600, **SETTINGS)
@given(base=st.sampled_from([ISS, FLOCK, ISS + FLOCK, ISS[1:], ISS[1:] + FLOCK[1:], []]),
       ops=tle_ops, newline=st.sampled_from(["\n", "\r\n", "\r"]),
       raw=st.one_of(st.none(), st.binary(max_size=300)))
def test_corrupted_tle_files_load_or_are_refused(workdir, base, ops, newline, raw):
    path = str(workdir / "sats.tle")
    data = raw if raw is not None else newline.join(_corrupt(base, ops)).encode("utf-8",
                                                                                "surrogatepass")
    with open(path, "wb") as f:
        f.write(data)
    try:
        sats = load_tle_file(path)
    except OrbitError as e:
        refusal_is_well_formed(str(e), path, workdir)
    else:
        assert sats and all(s.id for s in sats)
    # the same file named by a configuration, with a key that makes load_config read it
    cfg = workdir / "tle.yaml"
    cfg.write_text(yaml.safe_dump({"constellation": {"tle_files": ["sats.tle"]},
                                   "link_emulator": {"satellite_ids": ["iss_zarya"]}}))
    loads_or_refuses(str(cfg), workdir)


bad_files = st.one_of(
    st.binary(min_size=1, max_size=200),
    st.lists(st.sampled_from(YAML_TOKENS), min_size=1, max_size=20).map(
        lambda t: "".join(t).encode("utf-8", "surrogatepass")),
    documents(Config).map(lambda d: yaml.safe_dump(d, sort_keys=False).encode()))


@settings(max_examples=4, **SETTINGS)
@given(data=bad_files)
def test_cli_check_refuses_generated_files_in_one_line(workdir, data):
    path = workdir / "cli.yaml"
    path.write_bytes(data)
    assume(loads_or_refuses(str(path), workdir) is None)   # the bad ones
    proc = subprocess.run([sys.executable, "-m", "bellshadow_ros.cli", "check", str(path)],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2, proc.stderr
    lines = (proc.stdout + proc.stderr).splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"bellshadow: {path}:"), lines
