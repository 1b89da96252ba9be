"""Every satellite's shadow at one instant, from one flat batch of (satellite, cell) pairs."""

from __future__ import annotations

import numpy as np

from ..earth.geometry import ecef_to_geodetic
from ..earth.grid import Grid
from ..earth.visibility import visible_cells
from ..physics.scenarios import REFERENCED, SUBSATELLITE, is_qcs
from .budget import resolve_reference
from .parallel import evaluate_in_tasks
from .params import ShadowParams
from .result import Shadow


def satellite_shadows(rng, scenario, satellite_ids, sat_pos, sat_vel, unix_ns, grid: Grid,
                      params: ShadowParams, reference=SUBSATELLITE) -> list:
    """One :class:`Shadow` per satellite (every scenario but the constellation's), from one flat
    batch of all satellites' visible (satellite, cell) pairs; inputs already checked by
    :func:`.engine.compute_shadows`. ``rng``: one generator for the batch, or a list of one per
    satellite (each satellite's draws are then its own, whatever the others)."""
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
            sampled=res["sampled"][sl]))
    return out
