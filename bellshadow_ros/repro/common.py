"""What every reproduction shares: the figure's record, its files, and the drawing helpers.

A figure module (one per result figure of the paper, ``bellshadow_ros/repro/<name>.py``)
defines ``NAME`` (the paper's label without ``fig:``, or a name of our own), ``TITLE``,
``PAPER_LABEL`` (the LaTeX label, or None for a figure beyond the paper) and
``make(ctx: Context) -> Figure``.  ``make`` computes every plotted number, draws the PNG with
matplotlib and returns a :class:`Figure` whose ``statements`` compare the paper with what we
measured.  :func:`Context.save` writes ``<name>.png``, ``<name>.json`` (every plotted number,
the parameters, the statements) and, when the figure logged one, ``<name>.rrd``.

Everything is deterministic: every draw comes from :meth:`Context.rng`, seeded from the
context's seed and the figure's name.  ``ctx.quick`` asks for a smaller variant (coarser grid,
fewer instants, shorter spans) that runs in seconds and still shows every qualitative
statement.
"""

from __future__ import annotations

import json
import os
import zlib
from dataclasses import asdict, dataclass, field

import numpy as np

#: The paper's cities (docs/physics.md §8), (latitude_deg, longitude_deg).
NYC = (40.7128, -74.0060)
WASHINGTON_DC = (38.9072, -77.0369)
BOSTON = (42.3601, -71.0589)


@dataclass
class Statement:
    """One line of a figure's comparison: what the paper states, what we measured.

    ``agrees``: True, False, or None where the paper gives nothing to compare (a value we
    report).  ``why``: the reason when it does not agree (or what the comparison rests on).
    """

    claim: str
    ours: str
    agrees: bool | None
    why: str = ""


@dataclass
class Figure:
    """One reproduced figure: its numbers (``data``: every plotted array or value, JSON-able
    after :func:`jsonable`), its parameters, its statements, and the files written."""

    name: str
    title: str
    paper_label: str | None
    caption: str
    params: dict
    data: dict
    statements: list = field(default_factory=list)
    quick: bool = False
    files: list = field(default_factory=list)

    def to_json(self) -> dict:
        d = asdict(self)
        d["statements"] = [asdict(s) if isinstance(s, Statement) else s for s in self.statements]
        return jsonable(d)


def jsonable(x):
    """``x`` with numpy arrays and scalars turned into lists and Python numbers; NaN and inf
    become None (JSON has neither)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if np.isfinite(x) else None
    return x


@dataclass
class Context:
    """Where and how a figure runs: ``out_dir`` for its files, ``quick`` for the small
    variant, ``seed`` the root of every generator, ``progress`` False to hide progress bars."""

    out_dir: str
    quick: bool = False
    seed: int = 20260621
    progress: bool = True
    workers: int = 1

    def rng(self, name: str, *keys) -> np.random.Generator:
        """A generator for one part of a figure: the same (seed, name, keys) always gives the
        same draws, and different parts never share one."""
        parts = [self.seed, zlib.crc32(name.encode())] + [
            zlib.crc32(str(k).encode()) for k in keys]
        return np.random.default_rng(parts)

    def bar(self, iterable, desc: str, total: int | None = None):
        """``iterable`` with a tqdm progress bar on stderr (hidden when not a terminal or
        with ``progress`` False)."""
        from tqdm.auto import tqdm
        return tqdm(iterable, desc=desc, total=total, leave=False,
                    disable=None if self.progress else True)

    def path(self, name: str, ext: str) -> str:
        os.makedirs(self.out_dir, exist_ok=True)
        return os.path.join(self.out_dir, f"{name}.{ext}")

    def save(self, fig: Figure, mpl_figure=None, rrd_path: str | None = None) -> Figure:
        """Write the PNG (from ``mpl_figure``), the JSON, and list the ``.rrd`` if one was
        written at ``rrd_path``; returns ``fig`` with ``files`` set (names relative to
        ``out_dir``)."""
        fig.quick = self.quick
        files = []
        if mpl_figure is not None:
            png = self.path(fig.name, "png")
            mpl_figure.savefig(png, dpi=110 if self.quick else 150)
            import matplotlib.pyplot as plt
            plt.close(mpl_figure)
            files.append(os.path.basename(png))
        if rrd_path is not None and os.path.exists(rrd_path):
            files.append(os.path.basename(rrd_path))
        files.append(f"{fig.name}.json")
        fig.files = files
        self.write_json(fig)
        return fig

    def write_json(self, fig: Figure) -> str:
        """Write ``<name>.json``: every plotted number, the parameters and the statements."""
        js = self.path(fig.name, "json")
        with open(js, "w", encoding="utf-8") as f:
            json.dump(fig.to_json(), f, indent=1, allow_nan=False)
        return js


# ------------------------------------------------------------------ drawing

def pyplot():
    """matplotlib's pyplot on the headless Agg backend, in the reproductions' style."""
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    plt.rcParams.update({
        "font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8,
        "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.dpi": 100,
        "axes.spines.top": False, "axes.spines.right": False, "savefig.bbox": "tight",
        "font.family": "DejaVu Sans", "image.cmap": "viridis",
    })
    return plt


def caption(mpl_figure, text: str) -> None:
    """The caption line under a figure (what it shows, with units and parameters)."""
    mpl_figure.text(0.5, -0.01, text, ha="center", va="top", fontsize=7.5, wrap=True)


def draw_outlines(ax, extent_deg=None, color="0.35", lw=0.5) -> None:
    """Natural Earth 110 m coastlines (and borders, thinner) on a longitude/latitude axes;
    ``extent_deg`` = (lon_min, lon_max, lat_min, lat_max) sets the limits."""
    from ..viz.earth import outlines
    o = outlines()
    for name, width in (("coastlines", lw), ("borders", 0.6 * lw)):
        for line in o[name]:
            lon = line[:, 1].copy()
            jump = np.flatnonzero(np.abs(np.diff(lon)) > 180.0)
            for seg_lat, seg_lon in zip(np.split(line[:, 0], jump + 1), np.split(lon, jump + 1)):
                ax.plot(seg_lon, seg_lat, color=color, lw=width, zorder=3)
    if extent_deg is not None:
        ax.set_xlim(extent_deg[0], extent_deg[1])
        ax.set_ylim(extent_deg[2], extent_deg[3])
    ax.set_xlabel("longitude (deg)")
    ax.set_ylabel("latitude (deg)")
    ax.set_aspect("equal", adjustable="box")


def draw_cells(ax, latitude_deg, longitude_deg, values=None, *, color=None, grid_step_deg=1.0,
               cmap="viridis", vmin=None, vmax=None, zorder=2, label=None):
    """Grid cells as square markers about one cell wide (a point grid, as on the map in
    Rerun: the shadow's sparse edge stays visible); coloured by ``values`` or one ``color``.
    Returns the scatter (for a colour bar)."""
    lat = np.asarray(latitude_deg, float)
    lon = np.asarray(longitude_deg, float)
    # marker size in points^2 from the cell's width in data units and the axes' scale
    fig = ax.figure
    bbox = ax.get_window_extent().transformed(fig.dpi_scale_trans.inverted())
    x0, x1 = ax.get_xlim()
    width_pt = bbox.width * 72.0 * grid_step_deg / max(abs(x1 - x0), 1e-9)
    s = max(width_pt, 0.6) ** 2
    kw = dict(s=s, marker="s", linewidths=0, zorder=zorder, label=label)
    if values is None:
        return ax.scatter(lon, lat, c=[color or "tab:green"], **kw)
    return ax.scatter(lon, lat, c=np.asarray(values, float), cmap=cmap, vmin=vmin, vmax=vmax,
                      **kw)


def mark_cities(ax, cities: dict, color="crimson") -> None:
    """Cities as labelled dots: ``{"NYC": (lat, lon), ...}``."""
    for name, (lat, lon) in cities.items():
        ax.plot(lon, lat, "o", ms=3, color=color, zorder=5)
        ax.annotate(name, (lon, lat), xytext=(3, 3), textcoords="offset points", fontsize=7,
                    color=color, zorder=5)


def shadow_rrd(path: str, shadows_by_time: list, app_id: str = "bellshadow_reproduce") -> str:
    """Write ``path``: the Earth (globe, outlines, cities), the legend and each (sim time s,
    [Shadow, ...]) snapshot of ``shadows_by_time`` as the shadow node's recorder logs it, on
    the ``sim_time`` timeline. Returns ``path``."""
    import rerun as rr

    from ..viz.earth import log_earth
    from ..viz.legend import log_legend
    from ..viz.shadows import log_shadow, shadow_key
    rec = rr.RecordingStream(app_id, make_default=False)
    rec.save(path)
    log_earth(rec)
    log_legend(rec)
    for t_s, shadows in shadows_by_time:
        rec.set_time("sim_time", duration=float(t_s))
        for s in shadows:
            log_shadow(rec, s.scenario, shadow_key(s.satellite_ids), s.latitude_deg,
                       s.longitude_deg, s.s_mean, s.passed, np.ones(s.cells.size, bool),
                       s.grid.step_deg, s.shadow_area_m2, s.visibility_area_m2,
                       s.pass_probability, s.expected_shadow_area_m2,
                       s.expected_shadow_area_sd_m2)
    rec.flush()
    rec.disconnect()
    return path


def overhead(latitude_deg: float, longitude_deg: float, altitude_m: float = 500e3,
             heading_deg: float = 0.0):
    """(position_ecef_m, velocity_ecef_mps) of a satellite on a circular orbit directly above
    (``latitude_deg``, ``longitude_deg``) at ``altitude_m``, moving towards ``heading_deg``
    (0 north: a polar orbit's northbound pass) at the circular orbital speed (the Earth's
    rotation under it is neglected: < 7 % of the ground speed at 500 km)."""
    from ..core.earth.geometry import enu_basis, geodetic_to_ecef
    lat, lon = np.radians(latitude_deg), np.radians(longitude_deg)
    pos = np.asarray(geodetic_to_ecef(lat, lon, altitude_m), float)
    e, n, _ = np.asarray(enu_basis(lat, lon), float)
    h = np.radians(heading_deg)
    speed = np.sqrt(3.986004418e14 / np.linalg.norm(pos))
    return pos, speed * (np.sin(h) * e + np.cos(h) * n)


def shadow_stats(s) -> dict:
    """The figures of one :class:`~..core.shadow.Shadow` a reproduction reports (km^2)."""
    return {"shadow_area_km2": s.shadow_area_m2 / 1e6,
            "visibility_area_km2": s.visibility_area_m2 / 1e6,
            "fraction": s.fraction, "edge_density": s.edge_density,
            "n_visible_cells": int(s.cells.size), "n_shadow_cells": int(s.passed.sum())}
