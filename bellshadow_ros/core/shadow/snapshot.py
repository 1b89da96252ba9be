"""Every satellite's shadow at one instant, from one flat batch of (satellite, cell) pairs."""

from __future__ import annotations

import numpy as np

from ..earth.geometry import ecef_to_geodetic
from ..earth.grid import Grid
from ..earth.visibility import visible_cells
from ..physics.scenarios import REFERENCED, SUBSATELLITE, is_qcs
from . import tabulated_snapshot
from .budget import resolve_reference
from .parallel import evaluate_in_tasks
from .params import MONTE_CARLO, ShadowParams
from .result import Shadow


def satellite_shadows(rng, scenario, satellite_ids, sat_pos, sat_vel, unix_ns, grid: Grid,
                      params: ShadowParams, reference=SUBSATELLITE) -> list:
    """One :class:`Shadow` per satellite (every scenario but the constellation's), from one flat
    batch of all satellites' visible (satellite, cell) pairs; inputs already checked by
    :func:`.engine.compute_shadows`. ``rng``: one generator for the batch, or a list of one per
    satellite (each satellite's draws are then its own, whatever the others)."""
    if params.engine != MONTE_CARLO and scenario in tabulated_snapshot.SCENARIOS:
        return _tabulated(rng, scenario, satellite_ids, sat_pos, sat_vel, unix_ns, grid,
                          params, reference)
    per_sat = [visible_cells(grid, sat_pos[k], params.ground.elevation_mask_deg)[0]
               for k in range(len(satellite_ids))]
    sizes = [c.size for c in per_sat]
    sat_idx = np.repeat(np.arange(len(satellite_ids)), sizes)
    cells = np.concatenate(per_sat) if per_sat else np.zeros(0, int)
    refs, ref_index = None, None
    if scenario in REFERENCED:
        refs = [resolve_reference(reference, sat_pos[k], params) for k in range(len(sizes))]
        if not isinstance(reference, str):
            refs = [refs[0]] * len(sizes)
        ref_index = sat_idx
    groups = list(zip(rng, sizes)) if isinstance(rng, (list, tuple)) else None
    res = evaluate_in_tasks(rng, scenario, params, sat_pos[sat_idx], sat_vel[sat_idx],
                            grid.position_m[cells], grid.latitude_deg[cells],
                            grid.longitude_deg[cells], refs, ref_index, groups=groups)
    tabulated = params.engine != MONTE_CARLO
    out = []
    lo = 0
    for k, sid in enumerate(satellite_ids):
        sl = slice(lo, lo + sizes[k])
        lo += sizes[k]
        lat, lon, _ = ecef_to_geodetic(sat_pos[k])
        ref = None if refs is None else (refs[k].id, refs[k].latitude_deg, refs[k].longitude_deg)
        out.append(Shadow(
            scenario=scenario, satellite_ids=[sid], unix_ns=int(unix_ns), grid=grid,
            cells=per_sat[k], s_mean=res["s_mean"][sl], s_sigma=res["s_sigma"][sl],
            n_undefined=res["n_undefined"][sl], qber=res["qber"][sl],
            coincidences_per_run=res["coincidences_per_run"][sl], passed=res["passed"][sl],
            params=params, subsatellite_deg=(float(np.degrees(lat)), float(np.degrees(lon))),
            reference=ref, t_bin_s=res["t_bin_s"][sl] if is_qcs(scenario) else None,
            sampled=res["sampled"][sl],
            pass_probability=res["pass_probability"][sl] if tabulated else None))
    return out


def _references(scenario, reference, sat_pos, params):
    """One resolved reference per satellite (None for scenarios without one)."""
    if scenario not in REFERENCED:
        return None
    if not isinstance(reference, str):
        return [resolve_reference(reference, sat_pos[0], params)] * sat_pos.shape[0]
    return [resolve_reference(reference, sat_pos[k], params) for k in range(sat_pos.shape[0])]


def _tabulated(rng, scenario, satellite_ids, sat_pos, sat_vel, unix_ns, grid, params,
               reference):
    """:func:`satellite_shadows` with the tabulated or asymptotic engine
    (:mod:`.tabulated_snapshot`):
    ``rng`` one generator (spawned into one per satellite) or a list of one per satellite."""
    refs = _references(scenario, reference, sat_pos, params)
    per_sat = tabulated_snapshot.tabulated_satellites(scenario, params, grid, sat_pos, sat_vel,
                                                      refs)
    rngs = list(rng) if isinstance(rng, (list, tuple)) else rng.spawn(len(satellite_ids))
    verdicts = tabulated_snapshot.draw_verdicts(rngs, per_sat)
    out = []
    for k, sid in enumerate(satellite_ids):
        c = per_sat[k]
        n = c["cells"].size
        for key in ("s_mean", "s_sigma", "qber"):
            if key not in c:
                c[key] = np.full(n, np.nan)
        lat, lon, _ = ecef_to_geodetic(sat_pos[k])
        ref = None if refs is None else (refs[k].id, refs[k].latitude_deg, refs[k].longitude_deg)
        out.append(Shadow(
            scenario=scenario, satellite_ids=[sid], unix_ns=int(unix_ns), grid=grid,
            cells=c["cells"], s_mean=c["s_mean"], s_sigma=c["s_sigma"],
            n_undefined=np.full(n, -1, np.int64), qber=c["qber"],
            coincidences_per_run=c["coincidences_per_run"], passed=verdicts[k], params=params,
            subsatellite_deg=(float(np.degrees(lat)), float(np.degrees(lon))), reference=ref,
            sampled=c["sampled"], pass_probability=c["pass_probability"]))
    return out
