"""The public Python API of bellshadow: shadows, pass series, link budgets, rates and Bell
tests from a script or a notebook, without ROS.

Everything here is the same code the node graph runs.  :func:`snapshot` gives the shadows the
shadow node publishes for a config and an instant (same seed, same draws); :func:`pass_series`
a station pair's Bell test along a pass; the rest are the core's own functions::

    from bellshadow_ros import api

    cfg = api.load_config("config/default.yaml")
    for s in api.snapshot(cfg, "single_downlink", "2026-06-21T00:07:30Z"):
        print(s.satellite_ids, s.shadow_area_m2 / 1e6, "km^2", s.fraction)

Units are SI and in every name (``range_m``, ``t_acq_s``, ``background_rate_hz``); the model
is written down in ``docs/physics.md``.
"""

from __future__ import annotations

import numpy as np

from .core.config import ConfigError, load_config
from .core.earth.grid import GRID_KINDS, Grid, make_grid
from .core.earth.orbits import Constellation, load_tle_file, polar_ring, walker
from .core.earth.stations import GroundStation, station_from_dict
from .core.earth.time import skyfield_time, timescale, utc_to_unix_ns
from .core.graph.ephemeris import EphemerisModel
from .core.physics import scenarios
from .core.physics.bell import BellTest, Settings, bell_test, ideal_chsh
from .core.physics.channel import (
    Hardware,
    downlink_transmittance,
    hardware_from_config,
    uplink_transmittance,
)
from .core.physics.rates import LinkBudget, SwapBudget, coincidence_rates, expected_visibility
from .core.physics.scenarios import REFERENCED, SHADOW_SCENARIOS, SUBSATELLITE
from .core.physics.tables import sample_swap_tables, sample_tables
from .core.shadow import (
    Shadow,
    ShadowParams,
    compute_shadows,
    graph_shadows,
    pair_series,
    scenario_rng,
)

__all__ = [
    "BellTest", "ConfigError", "Constellation", "EphemerisModel", "GRID_KINDS", "Grid",
    "GroundStation", "Hardware", "LinkBudget", "REFERENCED", "SHADOW_SCENARIOS", "SUBSATELLITE",
    "Settings", "Shadow", "ShadowParams", "SwapBudget", "bell_test", "coincidence_rates",
    "compute_shadows", "downlink_transmittance", "graph_shadows", "scenario_rng",
    "expected_visibility",
    "hardware_from_config", "ideal_chsh", "load_config", "load_tle_file", "make_grid",
    "pair_series", "pass_series", "polar_ring", "sample_swap_tables", "sample_tables", "scenarios",
    "skyfield_time", "snapshot", "station_from_dict", "timescale", "uplink_transmittance",
    "utc_to_unix_ns", "walker",
]


def _unix_ns(at) -> int:
    return utc_to_unix_ns(at, "at") if isinstance(at, str) else int(at)


def _station(model: EphemerisModel, station):
    if station is None or isinstance(station, GroundStation):
        return station
    if station == SUBSATELLITE:
        return SUBSATELLITE
    for st in model.registry:
        if st.id == station:
            return st
    raise ValueError(f"station {station!r} is not in the config (known: "
                     f"{', '.join(model.registry.ids)}, or {SUBSATELLITE!r})")


def snapshot(cfg: dict, scenario: str, at, *, satellite_ids=None, reference=None,
             grid: Grid | None = None, params: ShadowParams | None = None) -> list:
    """The shadows of ``scenario`` at instant ``at`` (ISO 8601 UTC or integer ns since the
    Unix epoch), one :class:`Shadow` per satellite of the config's constellation (one for the
    whole constellation in ``"constellation"``).

    Defaults come from ``cfg`` as in the shadow node: its grid (``shadow.grid_step_deg``,
    ``grid_kind``), its reference station (``shadow.reference_station``, a station id or
    ``"subsatellite"``; a :class:`GroundStation` works too), :meth:`ShadowParams.from_config`
    and the generator of (``seed``, scenario, instant), so the result equals the message the
    node publishes at that instant.
    """
    model = EphemerisModel.from_config(cfg)
    ns = _unix_ns(at)
    state, _ = model.at_unix_ns(ns)
    keep = np.asarray(state.ok, bool)
    if satellite_ids is not None:
        unknown = [s for s in satellite_ids if s not in state.ids]
        if unknown:
            raise ValueError(f"satellite_ids: unknown {unknown} (known: {', '.join(state.ids)})")
        keep &= np.isin(state.ids, list(satellite_ids))
    ids = [i for i, k in zip(state.ids, keep) if k]
    grid = grid or make_grid(cfg["shadow"]["grid_step_deg"], cfg["shadow"]["grid_kind"])
    params = params or ShadowParams.from_config(cfg)
    ref = _station(model, reference or cfg["shadow"]["reference_station"])
    return graph_shadows(cfg["seed"], scenario, ids, state.position_ecef_m[keep],
                         state.velocity_ecef_mps[keep], ns, grid, params, ref)


def pass_series(cfg: dict, scenario: str, station_b, satellite_id: str, start, duration_s: float,
                step_s: float = 10.0, *, station_a=None, params: ShadowParams | None = None,
                seed: int | None = None) -> dict:
    """Bell test of one satellite with station ``station_b`` (and reference ``station_a`` in
    the referenced scenarios; ids of the config's stations or :class:`GroundStation` s) every
    ``step_s`` seconds from ``start`` for ``duration_s``: :func:`pair_series` with a
    ``times_unix_ns`` array added.  The generator is seeded from ``seed`` (default: the
    config's)."""
    model = EphemerisModel.from_config(cfg)
    if satellite_id not in model.constellation.ids:
        raise ValueError(f"satellite_id {satellite_id!r} is not in the constellation")
    k = model.constellation.ids.index(satellite_id)
    t_ns = _unix_ns(start) + np.arange(0, int(round(duration_s / step_s)) + 1,
                                       dtype=np.int64) * int(round(step_s * 1e9))
    st = model.constellation.at(skyfield_time(t_ns))
    rng = np.random.default_rng(cfg["seed"] if seed is None else seed)
    out = pair_series(rng, scenario, st.position_ecef_m[k], st.velocity_ecef_mps[k],
                      _station(model, station_b), params or ShadowParams.from_config(cfg),
                      _station(model, station_a))
    out["times_unix_ns"] = t_ns
    return out
