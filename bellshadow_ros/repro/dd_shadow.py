"""``fig:dd_shadow``: double-downlink Bell shadows against New York City along a real pass
of the default polar 500 km orbit (SGP4), snapshots over 450 s (10 ms runs, 30 runs, 1 sigma,
1 kHz background and 100 Hz dark counts at every ground end, 1e7 pairs/s)."""

from __future__ import annotations

import numpy as np

from ..core.earth.geometry import enu_basis, geodetic_to_ecef, ground_links
from ..core.earth.grid import make_grid
from ..core.earth.orbits import Constellation, polar_ring, timescale
from ..core.earth.stations import GroundStation
from ..core.shadow import ShadowParams, compute_shadow, pair_series
from .common import (
    BOSTON,
    NYC,
    WASHINGTON_DC,
    Figure,
    Statement,
    caption,
    draw_cells,
    draw_outlines,
    pyplot,
    shadow_rrd,
    shadow_stats,
)

NAME = "dd_shadow"
PAPER_LABEL = "fig:dd_shadow"
TITLE = "Double-downlink Bell shadows against New York City along a pass"

#: The default config's orbit: overhead NYC about 450 s after the epoch.
EPOCH = "2026-06-21T00:00:00Z"
RAAN_DEG, PHASE_DEG = 197.0, 12.2
ALTITUDE_M = 500e3
T_ACQ_S, BACKGROUND_HZ, DARK_HZ = 1e-2, 1e3, 100.0
CITIES = {"NYC": NYC, "Boston": BOSTON, "DC": WASHINGTON_DC}
EARTH_R_M = 6371.0e3


def params(accidental_model: str = "paper") -> ShadowParams:
    """The setting of this figure (the paper gives no t_acq for it: we take the 10 ms and
    1 kHz of its double-downlink network figure, fig:q_net_compare)."""
    return ShadowParams(key_settings=False, t_acq_s=T_ACQ_S, n_runs=30, n_sigma=1.0,
                        accidental_model=accidental_model).with_(
        background_rate_hz=BACKGROUND_HZ, dark_count_rate_hz=DARK_HZ)


def _station(name: str) -> GroundStation:
    lat, lon = CITIES[name]
    return GroundStation(name.lower(), lat, lon, background_rate_hz=BACKGROUND_HZ,
                         dark_count_rate_hz=DARK_HZ)


def _ang_km(lat1, lon1, lat2, lon2):
    """Great-circle distance (km, spherical Earth) between points in degrees."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dl = np.radians(np.asarray(lon2) - np.asarray(lon1))
    c = np.sin(p1) * np.sin(p2) + np.cos(p1) * np.cos(p2) * np.cos(dl)
    return EARTH_R_M / 1e3 * np.arccos(np.clip(c, -1.0, 1.0))


def _circle(lat_deg, lon_deg, radius_rad, n=181):
    """(lat, lon) of a small circle of geocentric radius ``radius_rad`` (spherical Earth)."""
    p, lam = np.radians(lat_deg), np.radians(lon_deg)
    b = np.linspace(0.0, 2 * np.pi, n)
    lat2 = np.arcsin(np.sin(p) * np.cos(radius_rad) + np.cos(p) * np.sin(radius_rad) * np.cos(b))
    lon2 = lam + np.arctan2(np.sin(b) * np.sin(radius_rad) * np.cos(p),
                            np.cos(radius_rad) - np.sin(p) * np.sin(lat2))
    return np.degrees(lat2), np.degrees(lon2)


def _nearest_cell(s, lat, lon) -> int | None:
    """Index into ``s.cells`` of the visible cell nearest (lat, lon), or None when the
    nearest is more than one cell away (not visible)."""
    if s.cells.size == 0:
        return None
    d = _ang_km(lat, lon, s.latitude_deg, s.longitude_deg)
    i = int(np.argmin(d))
    return i if d[i] < 111.2 * s.grid.step_deg else None


def _mark_cities(ax, color="crimson") -> None:
    """The three cities with labels placed apart (NYC, Boston and DC are close on the map)."""
    offsets = {"NYC": (-22, 4), "Boston": (4, 3), "DC": (-12, -10)}
    for name, (lat, lon) in CITIES.items():
        ax.plot(lon, lat, "o", ms=2.5, color=color, zorder=7)
        ax.annotate(name, (lon, lat), xytext=offsets[name], textcoords="offset points",
                    fontsize=6.5, color=color, zorder=7)


def _fmt(values, spec=".2f") -> str:
    return ", ".join(format(v, spec) for v in values)


def _in_shadow(s, lat, lon) -> bool:
    i = _nearest_cell(s, lat, lon)
    return bool(i is not None and s.passed[i])


def make(ctx) -> Figure:
    step = 1.0 if ctx.quick else 0.5
    n_snap = 3 if ctx.quick else 7
    scan_dt = 25.0 if ctx.quick else 10.0
    grid = make_grid(step)
    cons = Constellation(polar_ring(1, ALTITUDE_M, EPOCH, raan_deg=RAAN_DEG,
                                    phase_deg=PHASE_DEG))
    ts = timescale()
    epoch_unix_ns = int(ts.utc(2026, 6, 21, 0, 0).utc_datetime().timestamp()) * 10**9

    # --- visibility period of NYC (1 s samples) and the satellite's track
    tt = np.arange(0.0, 1200.0, 1.0)
    st = cons.at(ts.utc(2026, 6, 21, 0, 0, tt))
    pos, vel = st.position_ecef_m[0], st.velocity_ecef_mps[0]
    sub_lat, sub_lon = np.degrees(st.latitude_rad[0]), np.degrees(st.longitude_rad[0])
    nyc_r = np.radians(NYC)
    g = ground_links(pos, vel, geodetic_to_ecef(nyc_r[0], nyc_r[1], 0.0),
                     enu_basis(nyc_r[0], nyc_r[1]))
    el_deg = np.degrees(g.elevation_rad)
    vis_t = tt[el_deg >= 0.0]
    vis10_t = tt[el_deg >= 10.0]
    visibility_period_s = float(vis_t.max() - vis_t.min() + 1.0)
    visibility10_period_s = float(vis10_t.max() - vis10_t.min() + 1.0)
    t_overhead = float(tt[np.argmax(el_deg)])

    # --- NYC's own test against itself (a second station at NYC), every 5 s of the pass
    t_ser = np.arange(float(vis_t.min()), float(vis_t.max()) + 1.0, 5.0)
    k_ser = t_ser.astype(int)
    nyc = _station("NYC")
    self_series = {}
    for model in ("paper", "physical"):
        r = pair_series(ctx.rng(NAME, "self", model), "double_downlink", pos[k_ser],
                        vel[k_ser], GroundStation("nyc2", *NYC, background_rate_hz=BACKGROUND_HZ,
                                                  dark_count_rate_hz=DARK_HZ),
                        params(model), station_a=nyc)
        self_series[model] = dict(t_s=t_ser, passed=r["passed"], margin=r["margin"])

    # --- when does a Bell shadow against NYC exist? (paper model, a scan of the pass)
    scan_t = np.arange(float(vis_t.min()), float(vis_t.max()) + 1.0, scan_dt)
    scan_frac, scan_n = [], []
    for t in ctx.bar(scan_t, "dd_shadow: scan of the pass"):
        k = int(t)
        s = compute_shadow(ctx.rng(NAME, "scan", t), "double_downlink", "polar_500km", pos[k],
                           vel[k], epoch_unix_ns + k * 10**9, grid, params("paper"), nyc)
        scan_frac.append(s.fraction)
        scan_n.append(int(s.passed.sum()))
    scan_frac, scan_n = np.array(scan_frac), np.array(scan_n)
    exists_t = scan_t[scan_n > 0]
    shadow_span = (float(exists_t.min()), float(exists_t.max()))
    # snapshots: evenly over the part of the pass where at least 1 % of the visible area passes
    solid_t = scan_t[scan_frac >= 0.01]
    snap_t = np.round(np.linspace(solid_t.min(), solid_t.max(), n_snap))
    if t_overhead not in snap_t and n_snap % 2:
        snap_t[n_snap // 2] = t_overhead   # the symmetric instant, NYC under the satellite

    # --- the snapshots (both accidental models)
    shadows, rows = {}, []
    for model in ctx.bar(("paper", "physical"), "dd_shadow: accidental models"):
        p = params(model)
        for t in snap_t:
            k = int(t)
            s = compute_shadow(ctx.rng(NAME, model, t), "double_downlink", "polar_500km",
                               pos[k], vel[k], epoch_unix_ns + k * 10**9, grid, p, nyc)
            shadows[(model, t)] = s
            clat, clon = s.centroid_deg()
            # cells on the satellite's side of NYC vs the far side (along the NYC-sub-sat line)
            d_sat = _ang_km(NYC[0], NYC[1], sub_lat[k], sub_lon[k])
            lat_p, lon_p = s.latitude_deg[s.passed], s.longitude_deg[s.passed]
            if d_sat > 50.0:
                toward = (_ang_km(lat_p, lon_p, sub_lat[k], sub_lon[k])
                          < _ang_km(lat_p, lon_p, NYC[0], NYC[1]))
            else:   # overhead: north vs south of NYC
                toward = lat_p < NYC[0]
            rows.append(dict(
                accidental_model=model, t_s=float(t), subsatellite_lat_deg=float(sub_lat[k]),
                subsatellite_lon_deg=float(sub_lon[k]), nyc_elevation_deg=float(el_deg[k]),
                subsatellite_to_nyc_km=float(d_sat), centroid_lat_deg=clat,
                centroid_lon_deg=clon,
                centroid_to_nyc_km=float(_ang_km(clat, clon, *NYC)) if np.isfinite(clat)
                else float("nan"),
                centroid_to_subsatellite_km=float(_ang_km(clat, clon, sub_lat[k], sub_lon[k]))
                if np.isfinite(clat) else float("nan"),
                n_cells_satellite_side=int(toward.sum()),
                n_cells_far_side=int((~toward).sum()),
                **{f"{c.lower()}_cell_in_shadow": _in_shadow(s, *CITIES[c]) for c in CITIES},
                **shadow_stats(s)))

    # --- the pair tests of the cities at the snapshot instants (exact positions, no grid)
    k_snap = snap_t.astype(int)
    city_tests = {}
    for model in ("paper", "physical"):
        for c in ("Boston", "DC"):
            r = pair_series(ctx.rng(NAME, "pair", model, c), "double_downlink", pos[k_snap],
                            vel[k_snap], _station(c), params(model), station_a=nyc)
            city_tests[f"{model}_{c}"] = dict(t_s=snap_t, passed=r["passed"],
                                              margin=r["margin"])

    paper = [r for r in rows if r["accidental_model"] == "paper"]
    phys = [r for r in rows if r["accidental_model"] == "physical"]

    # ------------------------------------------------------------ drawing
    plt = pyplot()
    n = len(snap_t)
    ncol = min(n, 4)
    nrow_small = int(np.ceil(n / ncol))
    fig = plt.figure(figsize=(2.9 * ncol + 1.0, 5.4 + 2.9 * nrow_small))
    gs = fig.add_gridspec(1 + nrow_small, ncol, height_ratios=[2.0] + [1.0] * nrow_small,
                          hspace=0.45, wspace=0.35)
    top = gs[0, :].subgridspec(1, 2, width_ratios=[max(ncol - 1, 1), 1], wspace=0.6)
    ax0 = fig.add_subplot(top[0, 0])
    axd = fig.add_subplot(top[0, 1])
    ext = (-112, -36, 14, 72)
    draw_outlines(ax0, ext)
    cmap = plt.get_cmap("plasma")
    tnorm = plt.Normalize(snap_t.min(), snap_t.max())
    gamma = np.arccos(EARTH_R_M / (EARTH_R_M + ALTITUDE_M))
    sc = None
    # largest shadows first, so that the smaller ones stay visible on top
    for t in sorted(snap_t, key=lambda t: -shadows[("paper", t)].passed.sum()):
        s = shadows[("paper", t)]
        col = cmap(tnorm(t))
        sc = draw_cells(ax0, s.latitude_deg[s.passed], s.longitude_deg[s.passed],
                        np.full(int(s.passed.sum()), t), grid_step_deg=step, cmap="plasma",
                        vmin=snap_t.min(), vmax=snap_t.max())
        k = int(t)
        clat, clon = _circle(sub_lat[k], sub_lon[k], gamma)
        ax0.plot(clon, clat, color=col, lw=0.8, ls="--", zorder=4)
        ax0.plot(sub_lon[k], sub_lat[k], "+", color="k", ms=6, zorder=6)
    ax0.plot(sub_lon[100:800], sub_lat[100:800], color="k", lw=0.6, zorder=4,
             label="ground track (visible from NYC)")
    ax0.plot([], [], "k+", label="sub-satellite point at a snapshot")
    ax0.plot([], [], "k--", lw=0.8, label="visibility shadow (0 deg elevation)")
    _mark_cities(ax0)
    ax0.legend(loc="lower left", fontsize=7)
    cb = fig.colorbar(sc, cax=ax0.inset_axes([1.03, 0.05, 0.03, 0.9]))
    cb.set_label("snapshot time after epoch (s)")
    ax0.set_title(f"{n} snapshots of the Bell shadow against NYC (paper model), "
                  "coloured by time")

    for model, mk in (("paper", "o-"), ("physical", "s--")):
        rr = [r for r in rows if r["accidental_model"] == model]
        axd.plot([r["t_s"] for r in rr], [r["centroid_to_subsatellite_km"] for r in rr], mk,
                 ms=3, lw=1, label=f"shadow centroid ({model})")
    axd.plot([r["t_s"] for r in paper], [r["subsatellite_to_nyc_km"] for r in paper],
             "k^:", ms=3, lw=1, label="NYC (the reference)")
    axd.set_xlabel("time after epoch (s)")
    axd.set_ylabel("distance from the sub-satellite point (km)")
    axd.set_title("The shadow follows the satellite,\nnot the reference")
    axd.legend(fontsize=6.5, loc="upper center")

    for i, t in enumerate(snap_t):
        ax = fig.add_subplot(gs[1 + i // ncol, i % ncol])
        k = int(t)
        e = (sub_lon[k] - 30, sub_lon[k] + 30, sub_lat[k] - 25, sub_lat[k] + 25)
        draw_outlines(ax, e)
        s = shadows[("paper", t)]
        draw_cells(ax, s.latitude_deg[~s.passed], s.longitude_deg[~s.passed], color="#d9e6f2",
                   grid_step_deg=step, zorder=1)
        draw_cells(ax, s.latitude_deg[s.passed], s.longitude_deg[s.passed],
                   color=cmap(tnorm(t)), grid_step_deg=step)
        ax.plot(sub_lon[k], sub_lat[k], "+", color="k", ms=7, zorder=6)
        _mark_cities(ax)
        own = "in" if _in_shadow(s, *NYC) else "outside"
        ax.set_title(f"t = {t:.0f} s: NYC at {el_deg[k]:.0f} deg elevation,\n"
                     f"{own} its own shadow; area fraction {s.fraction:.2f}", fontsize=8)
        if i % ncol:
            ax.set_ylabel("")
        if i // ncol < nrow_small - 1 and i + ncol < n:
            ax.set_xlabel("")
    caption(fig, f"Double downlink, polar 500 km (SGP4, epoch {EPOCH}, RAAN {RAAN_DEG} deg, "
                 f"phase {PHASE_DEG} deg), reference NYC. t_acq = {T_ACQ_S * 1e3:g} ms, 30 "
                 f"runs, 1 sigma, {BACKGROUND_HZ / 1e3:g} kHz background + {DARK_HZ:g} Hz dark "
                 f"counts at both ends, 1e7 pairs/s, paper accidental model, {step:g} deg cells."
                 " Small panels: light = visible, coloured = Bell test with NYC passes.")

    rrd = ctx.path(NAME, "rrd")
    shadow_rrd(rrd, [(float(t), [shadows[("paper", t)]]) for t in snap_t])

    # ------------------------------------------------------------ statements
    i_mid = int(np.argmin([r["subsatellite_to_nyc_km"] for r in paper]))
    mid = paper[i_mid]
    ends = [paper[0], paper[-1]]
    off_ok = all(r["centroid_to_nyc_km"] > 0.3 * r["subsatellite_to_nyc_km"]
                 and r["n_cells_satellite_side"] > 2 * max(r["n_cells_far_side"], 1)
                 for r in ends)
    sym_ok = mid["centroid_to_nyc_km"] < 1.5 * 111.2 * step
    sp = self_series["paper"]
    in_own = sp["t_s"][sp["passed"]]
    own_span = (float(in_own.min()), float(in_own.max())) if in_own.size else (np.nan, np.nan)
    sphys = self_series["physical"]
    in_own_phys = sphys["t_s"][sphys["passed"]]
    nyc_out = [r["t_s"] for r in paper if r["n_shadow_cells"] > 0 and not r["nyc_cell_in_shadow"]]
    pb, pd = city_tests["paper_Boston"]["passed"], city_tests["paper_DC"]["passed"]
    cb_ = [r["boston_cell_in_shadow"] for r in paper]
    cd_ = [r["dc_cell_in_shadow"] for r in paper]
    track_s = float(snap_t.max() - snap_t.min())

    def _ts(mask):
        sel = [f"{t:.0f}" for t, m in zip(snap_t, mask) if m]
        return ", ".join(sel) if sel else "none"

    statements = [
        Statement("The double-downlink shadow is symmetric about the reference only when the "
                  "reference is directly under the satellite.",
                  f"overhead (t = {mid['t_s']:.0f} s, sub-satellite point "
                  f"{mid['subsatellite_to_nyc_km']:.0f} km from NYC): centroid "
                  f"{mid['centroid_to_nyc_km']:.0f} km from NYC; first/last snapshot "
                  f"(sub-satellite point {ends[0]['subsatellite_to_nyc_km']:.0f} / "
                  f"{ends[1]['subsatellite_to_nyc_km']:.0f} km away): centroid "
                  f"{ends[0]['centroid_to_nyc_km']:.0f} / {ends[1]['centroid_to_nyc_km']:.0f} "
                  f"km from NYC, {ends[0]['centroid_to_subsatellite_km']:.0f} / "
                  f"{ends[1]['centroid_to_subsatellite_km']:.0f} km from the sub-satellite "
                  f"point; passing cells on the satellite's side : far side of NYC "
                  f"{ends[0]['n_cells_satellite_side']}:{ends[0]['n_cells_far_side']} and "
                  f"{ends[1]['n_cells_satellite_side']}:{ends[1]['n_cells_far_side']}",
                  bool(sym_ok and off_ok),
                  "each cell's loss grows with its distance from the satellite: the shadow is "
                  "pulled from the reference towards the sub-satellite point"),
        Statement("Near the edge of the visibility shadow the reference (NYC) can lie outside "
                  "its own shadow, while cells nearer the satellite still pass.",
                  f"NYC's cell fails in snapshots at t = {_fmt(nyc_out, '.0f') or 'none'} s "
                  f"(NYC elevation {paper[0]['nyc_elevation_deg']:.0f} / "
                  f"{paper[-1]['nyc_elevation_deg']:.0f} deg at the first/last) though "
                  f"{paper[0]['n_shadow_cells']} / {paper[-1]['n_shadow_cells']} cells pass; "
                  f"NYC with a second station at NYC passes only for t in "
                  f"[{own_span[0]:.0f}, {own_span[1]:.0f}] s of its visibility "
                  f"[{vis_t.min():.0f}, {vis_t.max():.0f}] s (physical model: "
                  f"{in_own_phys.min() if in_own_phys.size else float('nan'):.0f}-"
                  f"{in_own_phys.max() if in_own_phys.size else float('nan'):.0f} s)",
                  bool(len(nyc_out) > 0),
                  "NYC's own link is long and low near the horizon; cells under the "
                  "satellite compensate with a short link"),
        Statement("The shadow track lasts 450 s, close to the visibility period from NYC.",
                  f"a shadow against NYC exists for t = {shadow_span[0]:.0f}-"
                  f"{shadow_span[1]:.0f} s ({shadow_span[1] - shadow_span[0]:.0f} s, "
                  f"+-{scan_dt:.0f} s; snapshots span {track_s:.0f} s); NYC sees the satellite "
                  f"for {visibility_period_s:.0f} s above 0 deg "
                  f"({visibility10_period_s:.0f} s above 10 deg), overhead at "
                  f"t = {t_overhead:.0f} s; NYC passes its own test for "
                  f"{own_span[1] - own_span[0]:.0f} s",
                  bool(abs(visibility_period_s - 450.0) < 0.2 * 450.0
                       and abs(shadow_span[1] - shadow_span[0] - 450.0) < 0.2 * 450.0),
                  "with the paper's 0 deg mask the pass over NYC is visible for "
                  f"{visibility_period_s:.0f} s, but at {T_ACQ_S * 1e3:g} ms a shadow exists "
                  f"only while NYC's own link is short enough "
                  f"({shadow_span[1] - shadow_span[0]:.0f} s); 450 s matches the time above "
                  f"10 deg ({visibility10_period_s:.0f} s)"),
        Statement("Boston and Washington DC pass through different sub-regions of the shadow.",
                  f"snapshots (t, s) whose shadow holds the Boston cell: {_ts(cb_)}; the DC cell:"
                  f" {_ts(cd_)}; pair test at the exact city positions, Boston: {_ts(pb)}, DC: "
                  f"{_ts(pd)}; distance from the shadow centroid at the overhead snapshot: "
                  f"Boston {_ang_km(*BOSTON, mid['centroid_lat_deg'], mid['centroid_lon_deg']):.0f}"
                  f" km (NE), DC "
                  f"{_ang_km(*WASHINGTON_DC, mid['centroid_lat_deg'], mid['centroid_lon_deg']):.0f}"
                  " km (SW)",
                  bool((any(cb_) or pb.any()) and (any(cd_) or pd.any())),
                  "the two cities lie on opposite sides of NYC along the track"),
        Statement("(not stated) the shadows in the physical accidental model",
                  f"fractions {_fmt([r['fraction'] for r in phys])} (physical) vs "
                  f"{_fmt([r['fraction'] for r in paper])} (paper) at t = "
                  f"{', '.join(f'{t:.0f}' for t in snap_t)} s", None,
                  "docs/physics.md §3.5: at 1 kHz both models are dominated by loss; the "
                  "geometry effects above hold in both"),
    ]
    out = Figure(NAME, TITLE, PAPER_LABEL,
                 "Double-downlink Bell shadows against NYC along a real pass of the default "
                 f"polar 500 km orbit, {n} snapshots over {track_s:.0f} s.",
                 params=dict(grid_step_deg=step, t_acq_s=T_ACQ_S, n_runs=30, n_sigma=1.0,
                             background_rate_hz=BACKGROUND_HZ, dark_count_rate_hz=DARK_HZ,
                             source_rate_hz=1e7, altitude_m=ALTITUDE_M, epoch_utc=EPOCH,
                             raan_deg=RAAN_DEG, phase_deg=PHASE_DEG, reference="NYC",
                             reference_lat_lon_deg=list(NYC), snapshot_times_s=snap_t,
                             accidental_models=["paper", "physical"], engine="monte_carlo",
                             elevation_mask_deg=0.0),
                 data=dict(snapshots=rows, visibility_period_s=visibility_period_s,
                           visibility_period_10deg_s=visibility10_period_s,
                           visibility_start_s=float(vis_t.min()),
                           visibility_end_s=float(vis_t.max()), t_overhead_s=t_overhead,
                           track_duration_s=track_s, shadow_exists_s=list(shadow_span),
                           scan=dict(t_s=scan_t, fraction=scan_frac, n_shadow_cells=scan_n),
                           nyc_elevation_deg=dict(t_s=tt[::10], elevation_deg=el_deg[::10]),
                           nyc_self_test=self_series, city_pair_tests=city_tests,
                           cells={f"paper_{t:.0f}": dict(
                               latitude_deg=shadows[("paper", t)].latitude_deg,
                               longitude_deg=shadows[("paper", t)].longitude_deg,
                               passed=shadows[("paper", t)].passed) for t in snap_t}),
                 statements=statements)
    return ctx.save(out, fig, rrd)
