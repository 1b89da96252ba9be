"""The public Python API: the example of docs/api.md runs as a user runs it, and the API gives
the shadow node's shadows."""

import re
import subprocess
import sys

import numpy as np
from conftest import REPO

from bellshadow_ros import api


def readme_example() -> str:
    with open(f"{REPO}/docs/api.md", encoding="utf-8") as f:
        text = f.read()
    section = text.split("# Python API", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


def test_readme_example_runs():
    code = readme_example()
    assert len([x for x in code.splitlines() if x.strip()]) <= 12
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert re.match(r"\['ring_00'\] [0-9.e+]+ km\^2, 0\.\d\d of the visible area", lines[0])
    n_pass, n_all = map(int, re.findall(r"\d+", lines[1]))
    assert n_all == 61 and 0 < n_pass < n_all          # NYC-Boston pass, part of it passing
    assert 2.0 < float(lines[2].split("=")[1]) < 2 * np.sqrt(2)


def test_snapshot_is_the_shadow_nodes_shadow(repo):
    cfg = api.load_config(f"{REPO}/config/default.yaml")
    at = "2026-06-21T00:07:30Z"
    grid = api.make_grid(2.0)
    a = api.snapshot(cfg, "double_downlink", at, grid=grid)
    # what the shadow node computes for the same instant: its generator and reference
    model = api.EphemerisModel.from_config(cfg)
    ns = api.utc_to_unix_ns(at)
    state, _ = model.at_unix_ns(ns)
    nyc = next(s for s in model.registry if s.id == "nyc")
    b = api.graph_shadows(cfg["seed"], "double_downlink", list(state.ids),
                          state.position_ecef_m, state.velocity_ecef_mps, ns, grid,
                          api.ShadowParams.from_config(cfg), nyc)
    assert len(a) == len(b) == 1 and a[0].reference[0] == "nyc"
    np.testing.assert_array_equal(a[0].passed, b[0].passed)
    np.testing.assert_array_equal(a[0].s_mean, b[0].s_mean)


def test_every_public_name_exists():
    assert all(hasattr(api, name) for name in api.__all__)
