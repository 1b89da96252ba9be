"""The shadow engine's entry points: :func:`compute_shadows` and its generator per instant."""

from __future__ import annotations

import numpy as np

from ..earth.grid import Grid
from ..physics.scenarios import CONSTELLATION, SHADOW_SCENARIOS, SUBSATELLITE
from ..shard import stable_hash
from .constellation import constellation_shadow
from .params import SUN_BACKGROUND, ShadowParams
from .result import Shadow
from .snapshot import satellite_shadows


def compute_shadows(rng, scenario, satellite_ids, sat_pos, sat_vel, unix_ns, grid: Grid,
                    params: ShadowParams = ShadowParams(),  # noqa: B008
                    reference=SUBSATELLITE) -> list:
    """Shadows of ``scenario`` for every satellite at one instant: a list of :class:`.Shadow`.

    ``sat_pos`` / ``sat_vel``: (n_sat, 3) ECEF m and m/s at ``unix_ns``; ``reference``: a
    :class:`~..earth.stations.GroundStation` or ``"subsatellite"`` (referenced scenarios
    only).  Every random draw comes from ``rng``: one generator, or (every scenario but the
    constellation's) a list of one per satellite.  ``"constellation"``: one shadow for the
    whole constellation (:func:`.constellation.constellation_shadow`).
    """
    per_sat = isinstance(rng, (list, tuple))
    if not (isinstance(rng, np.random.Generator) or per_sat and scenario != CONSTELLATION
            and all(isinstance(r, np.random.Generator) for r in rng)):
        raise ValueError("rng must be a numpy.random.Generator (or, but for the constellation "
                         "scenario, a list of one per satellite)")
    if scenario not in SHADOW_SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SHADOW_SCENARIOS)}, got {scenario!r}")
    sat_pos = np.asarray(sat_pos, float).reshape(-1, 3)
    sat_vel = np.asarray(sat_vel, float).reshape(-1, 3)
    if len(satellite_ids) != sat_pos.shape[0] or sat_vel.shape != sat_pos.shape:
        raise ValueError("satellite_ids, sat_pos (n, 3) and sat_vel (n, 3) must agree")
    if not (np.isfinite(sat_pos).all() and np.isfinite(sat_vel).all()):
        raise ValueError("sat_pos / sat_vel contain non-finite values")
    if per_sat and len(rng) != len(satellite_ids):
        raise ValueError(f"{len(rng)} generators for {len(satellite_ids)} satellites")
    if not satellite_ids:
        return []
    params = params.for_scenario(scenario)      # the scenario's n_sigma, once
    if params.background_model == SUN_BACKGROUND and params.sun_direction_ecef is None:
        from dataclasses import replace

        from ..physics.noise import sun_direction_ecef
        params = replace(params, sun_direction_ecef=tuple(sun_direction_ecef(unix_ns)))
    if scenario == CONSTELLATION:
        return [constellation_shadow(rng, satellite_ids, sat_pos, sat_vel, unix_ns, grid,
                                     params, reference)]
    return satellite_shadows(rng, scenario, satellite_ids, sat_pos, sat_vel, unix_ns, grid,
                             params, reference)


def compute_shadow(rng, scenario, satellite_id, sat_pos, sat_vel, unix_ns, grid,
                   params: ShadowParams = ShadowParams(),  # noqa: B008
                   reference=SUBSATELLITE) -> Shadow:
    """One satellite's shadow (see :func:`compute_shadows`)."""
    return compute_shadows(rng, scenario, [satellite_id], sat_pos, sat_vel, unix_ns, grid,
                           params, reference)[0]



def shadow_instant_seed(seed: int, unix_ns: int, stream: int = 0) -> np.random.Generator:
    """The generator of the shadow at ``unix_ns``: same config seed, same instant -> same draws,
    whatever order shadows are computed in."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0x5AD0, int(stream),
                                                         int(unix_ns) // 1_000_000]))



def scenario_rng(seed: int, unix_ns: int, scenario: str) -> np.random.Generator:
    """The generator of ``scenario``'s shadows at ``unix_ns`` (:func:`shadow_instant_seed`
    with the scenario's stream): the shadow node and :func:`bellshadow_ros.api.snapshot`
    draw from it, so both give the same shadows."""
    return shadow_instant_seed(seed, unix_ns, SHADOW_SCENARIOS.index(scenario))


def satellite_rng(seed: int, unix_ns: int, scenario: str, satellite_id: str):
    """The generator of one satellite's ``scenario`` shadow at ``unix_ns``: its draws depend on
    nothing else, so a shard of the satellites gives the same shadows as the whole."""
    return np.random.default_rng(np.random.SeedSequence(
        [int(seed), 0x5AD0, SHADOW_SCENARIOS.index(scenario), int(unix_ns) // 1_000_000,
         stable_hash(satellite_id)]))


def graph_shadows(seed: int, scenario: str, satellite_ids, sat_pos, sat_vel, unix_ns,
                  grid: Grid, params: ShadowParams = ShadowParams(),  # noqa: B008
                  reference=SUBSATELLITE) -> list:
    """:func:`compute_shadows` with the graph's generators: the constellation's from
    :func:`scenario_rng`, every other scenario's from :func:`satellite_rng` per satellite
    (the shadow node and :func:`bellshadow_ros.api.snapshot` use this, so both give the same
    shadows, for any subset or shard of the satellites)."""
    rng = (scenario_rng(seed, unix_ns, scenario) if scenario == CONSTELLATION else
           [satellite_rng(seed, unix_ns, scenario, s) for s in satellite_ids])
    return compute_shadows(rng, scenario, list(satellite_ids), sat_pos, sat_vel, unix_ns, grid,
                           params, reference)
