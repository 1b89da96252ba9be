"""Whole-Earth Bell shadows (docs/physics.md §5, §6, §8).

A shadow is computed at one instant ``t`` for one satellite: every grid cell (see
:mod:`.grid`) from which the satellite is visible at ``t`` (elevation >= the cells' mask: the
*visibility shadow*) gets its own finite-statistics Monte Carlo, ``n_runs`` runs of
``t_acq_s`` drawn at count level (:func:`..physics.tables.sample_tables`,
:func:`..physics.tables.sample_swap_tables`)
and a strict Bell test (:func:`bell.bell_test`); the cell is in the *Bell shadow* when the test
passes at ``n_sigma``.  Run ``k`` is centred at ``t + (k + 1/2) t_acq``: the satellite moves
between runs (straight ECEF line at its velocity, < 1 m off over 0.3 s) and every end's
transmittance is interpolated linearly between the first and the last run (exact to well
below 1e-6 relative for t_acq <= 10 ms).  All (satellite, cell) pairs of all satellites form
one flat batch, processed in chunks of at most ``max_elements`` table entries, so memory
stays bounded at any grid step.

Scenarios (:data:`..physics.scenarios.SHADOW_SCENARIOS`); per-end transmittance and noise
come from :mod:`..physics.scenarios` (§2, §3, §5), with the satellite end's noise from
``sat_background_rate_hz`` / ``sat_dark_count_rate_hz``:

``single_downlink``  A = satellite (local: ``sat_detector_efficiency``, dark counts only);
                     B = the cell (``downlink_transmittance``, background + dark counts).
``single_uplink``    A = the cell (local: ``detector_efficiency``, dark counts only);
                     B = satellite (``uplink_transmittance``, satellite background + dark counts).
``double_downlink``  A = the reference station, B = the cell, both downlink ground ends.
``swap``             two single downlinks (satellite-reference, satellite-cell) joined by an
                     entanglement swap of success probability ``swap_probability``
                     (counts.SwapBudget).
``qber``             the double downlink against the reference with the QKD settings
                     (:meth:`bell.Settings.qkd`): in the shadow where the QBER pooled over the
                     runs is defined and < ``qber_max`` (and, optionally, rests on at least
                     ``qber_min_key_coincidences`` key-basis coincidences; default 1, the bare
                     definition).
``qcs_precision``    clock-sync precision ``t_bin = N_min |v_rad| / (R eta_up c)`` <= target
                     (:func:`scenarios.qcs_time_bin_s`, eta_up the product of the single
                     uplink's two ends, the paper's eta_up), at ``t``.
``qcs_secure``       ``qcs_precision`` intersected with the single-uplink Bell shadow at 1 sigma.
``constellation``    see :func:`constellation_shadow`.

The reference of ``double_downlink`` / ``swap`` / ``qber`` is a named
:class:`~.stations.GroundStation` (its own telescope, efficiency, noise and mask) or
``"subsatellite"``: the sub-satellite point at ``t`` with the grid's ground parameters.

Figures of a :class:`Shadow`: ``shadow_area_m2``, ``visibility_area_m2``, their ratio
``fraction`` and ``edge_density`` (the passing fraction, by area, of the visible cells in the
outer annulus of the shadow: angular distance from the shadow's centroid between 0.8 and 1.0 of
the farthest shadow cell's; 1 for a solid shadow, lower where finite statistics thin the edge).
"""

from .constellation import connect, constellation_shadow
from .engine import (
    compute_shadow,
    compute_shadows,
    graph_shadows,
    satellite_rng,
    scenario_rng,
    shadow_instant_seed,
)
from .params import GroundEnd, ShadowParams
from .result import Shadow
from .series import pair_series

__all__ = ["GroundEnd", "Shadow", "ShadowParams", "compute_shadow", "compute_shadows",
           "connect", "constellation_shadow", "pair_series", "scenario_rng", "shadow_instant_seed",
           "graph_shadows", "satellite_rng"]
