"""core/graph/count_plane.py: the count-mode windows of many single-downlink links drawn as rows
give, bit for bit, the windows the link emulator drew link by link (window_budget from the
interpolated samples, then count_window), with and without the Sun's backgrounds; links of
other scenarios or modes, and samples set one by one, stay link by link."""

from __future__ import annotations

import numpy as np
import yaml

from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.earth.stations import station_from_dict
from bellshadow_ros.core.graph.count_plane import draw_rows, split_rows
from bellshadow_ros.core.graph.link_state import (
    GeometryHistory,
    LinkSample,
    SampleColumns,
    SunBackgrounds,
    window_budget,
)
from bellshadow_ros.core.graph.plan import LinkPlanner
from bellshadow_ros.core.graph.window import PhysicsParams, count_window
from bellshadow_ros.core.physics.channel import hardware_from_config

SATS = [f"sat{i:02d}" for i in range(12)]
STATIONS = [{"id": "nyc", "latitude_deg": 40.7, "longitude_deg": -74.0},
            {"id": "paris", "latitude_deg": 48.9, "longitude_deg": 2.35,
             "background_rate_hz": 5000.0},
            {"id": "perth", "latitude_deg": -31.9, "longitude_deg": 115.9,
             "dark_count_rate_hz": 300.0}]


def _setup(tmp_path, **le):
    cfg = {"time": {"start_utc": "2026-06-21T00:00:00Z"},
           "constellation": {"synthetic": [{"kind": "polar_ring", "n_satellites": len(SATS)}]},
           "ground_stations": STATIONS, "bell": {"t_acq_s": 1e-3, "n_runs": 30},
           "link_emulator": {"test_period_s": 10.0, **le}}
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(cfg))
    cfg = load_config(str(path))
    planner = LinkPlanner(cfg["link_emulator"], cfg["bell"]["key_settings"])
    planner.set_stations({d["id"]: station_from_dict(d) for d in cfg["ground_stations"]})
    planner.set_satellites(SATS)
    planner.update()
    return cfg, planner


def _samples(rng, stamp_ns, ids, eta_lo=-0.01):
    """SampleColumns of ``ids``: most visible, eta_total in [eta_lo, 0.05)."""
    n = len(ids)
    values = np.column_stack([rng.uniform(5e5, 2e6, n), rng.uniform(-7e3, 7e3, n),
                              rng.uniform(0.2, 1.5, n), rng.uniform(1e-3, 7e-3, n),
                              rng.uniform(eta_lo, 0.05, n)])
    return SampleColumns(stamp_ns, {g: i for i, g in enumerate(ids)},
                         rng.random(n) < 0.8, values, sorted({g.split("__")[0] for g in ids}))


def _compare(cfg, planner, s0, s1, ks, sun=None):
    p = PhysicsParams.from_config(cfg)
    hw = hardware_from_config(cfg)
    history = GeometryHistory(8)
    history.add(s0.stamp_ns, s0)
    history.add(s1.stamp_ns, s1)
    compared = 0
    for k in ks:
        t0 = p.schedule.start_ns(k)
        br, visible = history.visible_links(t0, planner.plan, planner.version)
        rows, rest = split_rows(planner.plan, visible, *br)
        bgs = None if sun is None else sun.at(t0, planner.stations)
        drawn = draw_rows(rows, cfg["seed"], k, t0, *br, planner.stations, hw, p, bgs)
        assert set(rows.link_ids) | set(rest) == set(visible)
        for j, lid in enumerate(rows.link_ids):
            spec, settings = planner.plan[lid]
            wl = window_budget(spec, history.link_samples(spec, t0), planner.stations, hw,
                               backgrounds=bgs)
            want = count_window(cfg["seed"], lid, k, wl, settings, p)
            np.testing.assert_array_equal(drawn.tables[j], want.table, err_msg=f"{lid} {k}")
            assert (drawn.singles_a[j], drawn.singles_b[j]) == (want.singles_a, want.singles_b)
            assert drawn.accidentals_expected[j] == want.accidentals_expected
            assert drawn.tables[j].dtype == want.table.dtype
            compared += 1
    return compared, rest


def test_rows_draw_the_windows_link_by_link_draws(tmp_path):
    cfg, planner = _setup(tmp_path)
    ids = [f"{s}__{st['id']}" for s in SATS for st in STATIONS]
    rng = np.random.default_rng(5)
    epoch = PhysicsParams.from_config(cfg).schedule.epoch_ns
    s0 = _samples(rng, epoch, ids)
    s1 = _samples(rng, epoch + 1_000_000_000, ids)
    compared, rest = _compare(cfg, planner, s0, s1, [0, 1, 29, 417, 999])
    assert compared >= 5 * 20 and rest == []
    compared, _ = _compare(cfg, planner, s0, s1, [3, 700], sun=SunBackgrounds(2e5))
    assert compared >= 2 * 20


def test_other_links_and_samples_set_one_by_one_stay_link_by_link(tmp_path):
    cfg, planner = _setup(tmp_path, double_downlink_pairs=["nyc:paris"])
    ids = [f"{s}__{st['id']}" for s in SATS for st in STATIONS]
    rng = np.random.default_rng(6)
    epoch = PhysicsParams.from_config(cfg).schedule.epoch_ns
    s0 = _samples(rng, epoch, ids, eta_lo=0.001)
    s1 = _samples(rng, epoch + 1_000_000_000, ids, eta_lo=0.001)
    g = next(i for i in ids if s0.is_visible(i) and s1.is_visible(i))
    s1[g] = LinkSample(s1.stamp_ns, True, 1e6, 0.0, 1.0, 3e-3, 0.02)
    history = GeometryHistory(8)
    history.add(s0.stamp_ns, s0)
    history.add(s1.stamp_ns, s1)
    t0 = epoch + 5_000_000
    _, visible = history.visible_links(t0, planner.plan, planner.version)
    rows, rest = split_rows(planner.plan, visible, s0, s1)
    assert g in rest and g not in rows.link_ids
    assert any(planner.plan[lid][0].scenario == "double_downlink" for lid in rest)
    assert all(planner.plan[lid][0].scenario == "single_downlink" for lid in rows.link_ids)
    # plain dicts of samples (not columns): every link link by link
    assert split_rows(planner.plan, visible, dict(s0.items()), s1)[0] is None
