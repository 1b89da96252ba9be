"""The constellation's shadow: single downlinks joined by inter-satellite links
(docs/physics.md §5.5)."""

from __future__ import annotations

import numpy as np

from ..earth.visibility import hop_counts, space_link_graph
from ..physics.scenarios import CONSTELLATION, SINGLE_DOWNLINK, SWAP
from .budget import Ends, pair_geometry, resolve_reference, run_offsets, sun_backgrounds, zenith
from .montecarlo import evaluate_pairs, sample_and_test
from .params import CONNECTIVITY
from .result import Shadow
from .snapshot import satellite_shadows


def connect(in_shadow_a, in_shadow_b, hops):
    """Best satellite route between ground point A and each ground point B.

    ``in_shadow_a`` (n_sat,) bool: A lies in satellite i's (single-downlink) shadow;
    ``in_shadow_b`` (n_sat, m) bool likewise for m points B; ``hops`` from :func:`hop_counts`.
    Returns ``(n_hops, sat_a, sat_b)``, each (m,) int: the fewest space-space links of a route
    (-1: not connected) and the satellites serving A and B on it.  A route with ``h`` links
    needs ``h + 1`` swaps (one at every satellite on it).
    """
    a = np.asarray(in_shadow_a, bool)
    b = np.asarray(in_shadow_b, bool)
    h = np.where(hops >= 0, hops, np.iinfo(np.int64).max // 2)  # (n, n)
    big = np.iinfo(np.int64).max // 2
    cost = np.where(a[:, None, None] & b[None, :, :], h[:, :, None], big)  # (i, j, m)
    flat = cost.reshape(-1, cost.shape[-1])
    best = flat.argmin(axis=0)
    n_hops = flat[best, np.arange(flat.shape[1])]
    n = a.size
    sat_a, sat_b = best // n, best % n
    ok = n_hops < big
    return (np.where(ok, n_hops, -1), np.where(ok, sat_a, -1), np.where(ok, sat_b, -1))


def constellation_shadow(rng, satellite_ids, sat_pos, sat_vel, unix_ns, grid, params, reference,
                         adjacency=None) -> Shadow:
    """The constellation's shadow against a reference (docs/physics.md §5.5, §6).

    1. every satellite's single-downlink shadow, and the same test at the reference;
    2. space-space graph (:func:`space_link_graph` with ``params.atmosphere_margin_m``, or
       ``adjacency``; with ``params.space_links`` False no links at all, whatever
       ``adjacency`` says), a cell connects to the reference when each lies in the shadow of
       some satellite and those satellites are joined (:func:`connect`, fewest links; without
       links only the same satellite joins);
    3. ``params.constellation_reading``: ``"connectivity"`` (the paper's figure): a connected
       cell passes, with no further test (its ``s_mean`` / ``s_sigma`` are its own single
       downlink's, from the satellite serving it); ``"swap_test"``: the connected cells then
       need a passing swap test over that route: the two downlinks (reference via its
       satellite, cell via its), swapped with ``swap_probability ** (hops + 1)`` (one swap per
       satellite on the route; space-space entanglement taken as deterministic and ideal, as
       in the paper).
    The visibility shadow is the union of every satellite's; ``extra['hops']`` per cell,
    ``extra['reading']`` the reading, ``extra['connected']`` the connected cells.
    """
    sat_pos = np.asarray(sat_pos, float).reshape(-1, 3)
    sat_vel = np.asarray(sat_vel, float).reshape(-1, 3)
    n_sat = sat_pos.shape[0]
    singles = satellite_shadows(rng, SINGLE_DOWNLINK, satellite_ids, sat_pos, sat_vel, unix_ns,
                                grid, params)
    union = np.unique(np.concatenate([s.cells for s in singles]))
    member = np.zeros((n_sat, union.size), bool)
    for k, s in enumerate(singles):
        member[k, np.searchsorted(union, s.cells[s.passed])] = True
    refr = resolve_reference(reference, sat_pos[0], params)
    # single-downlink test at the reference, against every satellite
    rp = np.broadcast_to(refr.position_m, (n_sat, 3))
    rlat = np.full(n_sat, refr.latitude_deg)
    rlon = np.full(n_sat, refr.longitude_deg)
    pr = params.with_ground(refr.end)
    rres = evaluate_pairs(rng, SINGLE_DOWNLINK, pr, sat_pos, sat_vel, rp, rlat, rlon)
    ref_in = rres["passed"]
    if not params.space_links:
        adj = np.zeros((n_sat, n_sat), bool)
    elif adjacency is None:
        adj = space_link_graph(sat_pos, params.atmosphere_margin_m)
    else:
        adj = np.asarray(adjacency, bool)
    n_hops, sa, sb = connect(ref_in, member, hop_counts(adj))
    ok = n_hops >= 0
    passed = np.zeros(union.size, bool)
    s_mean = np.full(union.size, np.nan)
    s_sigma = np.full(union.size, np.nan)
    n_undef = np.zeros(union.size, np.int64)
    cpr = np.zeros(union.size)
    if ok.any() and params.constellation_reading == CONNECTIVITY:
        idx = np.flatnonzero(ok)
        passed[idx] = True
        for k in np.unique(sb[idx]):
            sel = idx[sb[idx] == k]
            pos = np.searchsorted(singles[k].cells, union[sel])
            s_mean[sel], s_sigma[sel] = singles[k].s_mean[pos], singles[k].s_sigma[pos]
            n_undef[sel] = singles[k].n_undefined[pos]
            cpr[sel] = singles[k].coincidences_per_run[pos]
    elif ok.any():
        idx = np.flatnonzero(ok)
        cells = union[idx]
        swap_probability = params.swap_probability ** (n_hops[idx] + 1).astype(float)
        # the swap needs the reference's downlink from sat_a and the cell's from sat_b: evaluate
        # the cell end with sat_b's state and the reference end with sat_a's.
        res = _swap_routes(rng, params, sat_pos, sat_vel, sa[idx], sb[idx], cells, grid, refr,
                           swap_probability)
        passed[idx] = res["passed"]
        s_mean[idx], s_sigma[idx] = res["s_mean"], res["s_sigma"]
        n_undef[idx], cpr[idx] = res["n_undefined"], res["coincidences_per_run"]
    return Shadow(scenario=CONSTELLATION, satellite_ids=list(satellite_ids),
                  unix_ns=int(unix_ns), grid=grid, cells=union, s_mean=s_mean, s_sigma=s_sigma,
                  n_undefined=n_undef, qber=np.full(union.size, np.nan),
                  coincidences_per_run=cpr, passed=passed, params=params,
                  subsatellite_deg=(float("nan"), float("nan")),
                  reference=(refr.id, refr.latitude_deg, refr.longitude_deg),
                  extra={"hops": n_hops, "reference_in_shadow_of": ref_in,
                         "satellite_shadows": singles, "connected": ok,
                         "reading": params.constellation_reading,
                         "space_links": bool(params.space_links)})


def _swap_routes(rng, p, sat_pos, sat_vel, sat_a, sat_b, cells, grid, refr, swap_probability):
    """Swap tests where the reference's downlink comes from ``sat_a`` and the cell's from
    ``sat_b`` (per pair), with per-pair ``swap_probability``."""
    dts = run_offsets(p)[1:]
    rpos, renu, rend = refr.position_m, refr.enu, refr.end
    m = cells.size
    r_rng, r_el, _ = pair_geometry(sat_pos[sat_a], sat_vel[sat_a], np.broadcast_to(rpos, (m, 3)),
                               np.broadcast_to(renu, (m, 3, 3)), dts)
    c_rng, c_el, _ = pair_geometry(sat_pos[sat_b], sat_vel[sat_b], grid.position_m[cells],
                               grid.enu(cells), dts)
    ends = Ends(c_rng, zenith(c_el, p.ground), None, r_rng, zenith(r_el, rend),
                 np.asarray(swap_probability, float))
    if p.sun_direction_ecef is not None:           # the Sun's background at both ends
        bg, bg_ref = sun_backgrounds(p, grid.up[cells], refr)
        ends.cell_background_rate_hz = bg
        ends.ref_background_rate_hz = np.broadcast_to(bg_ref, (m, 1))
    out = sample_and_test(rng, SWAP, p, ends, rend)
    out["passed"] = out["passed_test"]
    return out

