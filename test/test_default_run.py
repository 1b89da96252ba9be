"""The default run, as a user starts it (`bellshadow launch config/default.yaml` in a copy of
the config folder): it ends by itself, its recording is compact, and the end-of-run summary's
numbers are those the recording itself holds."""

from __future__ import annotations

import json
import math
import os

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: config/default.yaml's time.start_utc, 2026-06-21T00:00:00Z, ns since the Unix epoch.
START_NS = 1782000000 * 10**9
#: What the default run's recording may weigh (the issue's bound), bytes.
MAX_RRD_BYTES = 5_000_000


def rows(store, entity):
    """(sim ns, value) rows of one scalar entity, in time order."""
    t = store.reader(index="sim_time", contents=entity).to_arrow_table().sort_by("sim_time")
    times = t.column("sim_time").cast("int64").to_pylist()
    values = [v[0] if v else math.nan for v in t.column(f"{entity}:Scalars:scalars").to_pylist()]
    return list(zip(times, values))


def test_the_default_run_is_compact_and_its_summary_is_its_recording(sim_paced_runs):
    # `bellshadow launch default.yaml --summary-json summary.json` in a copy of the config
    # folder (conftest: side by side with the README's other runs)
    code, out, tmp_path = sim_paced_runs.result("default")
    summary_json = tmp_path / "summary.json"
    assert code == 0, out[-4000:]
    rrd = tmp_path / "out" / "bellshadow.rrd"
    assert rrd.stat().st_size <= MAX_RRD_BYTES, (rrd.stat().st_size, out[-2000:])
    assert f"Recording: {rrd} (" in out and "Run summary (" in out

    summary = json.loads(summary_json.read_text())
    from rerun.chunk import RrdReader
    store = RrdReader(str(rrd)).store().stream().collect()
    # the recording starts with sim time: the clock waits for every node to read the state
    sat = store.reader(index="sim_time", contents="/world/satellites").to_arrow_table()
    first_ns = min(sat.column("sim_time").cast("int64").to_pylist())
    assert first_ns - START_NS <= 1_000_000_000, (first_ns - START_NS) / 1e9
    assert len(summary["links"]) == 5
    for lid, got in summary["links"].items():
        lower = rows(store, f"/plots/s/{lid}/lower")
        assert got["tests"] == len(lower) > 10, lid
        finite = [v for _, v in lower if math.isfinite(v)]
        assert got["passed"] == sum(v >= 2.0 for v in finite), lid
        assert got["best_margin"] == (max(finite) if finite else None), lid
        qber = [v for _, v in rows(store, f"/plots/qber/{lid}") if math.isfinite(v)]
        if qber:
            assert math.isclose(got["mean_qber"], float(np.mean(qber)), rel_tol=1e-12), lid
    for sc, got in summary["shadows"].items():
        by_t = {}
        prefix = f"/plots/shadow_area/{sc}/"
        entities = {e for e in store.schema().entity_paths()
                    if e.startswith(prefix) and e.endswith("/shadow")}
        assert entities, sc
        for e in entities:
            for t, v in rows(store, e):
                by_t[t] = by_t.get(t, 0.0) + v
        assert math.isclose(got["peak_area_km2"], max(by_t.values()), rel_tol=1e-9), sc
