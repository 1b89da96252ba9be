"""The viewer layout: the globe over the legend on the left; the map and the plots on the right;
the time panel on ``sim_time``, and the map framed over the pass."""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..core.earth.geometry import WGS84_A_M
from . import style
from .earth import outlines
from .legend import LEGEND_ENTITY

#: The timeline everything is logged on (:mod:`.recorder`) and the viewer opens on: sim time
#: (UTC) from the message header stamps.
TIMELINE = "sim_time"
#: Where the plots' series legends sit.
LEGEND = rrb.PlotLegend(corner=rrb.Corner2D.LeftBottom)
#: Camera distance from the Earth's centre, Earth radii.
EYE_DISTANCE_RE = 3.2
#: The map's region outlines (:func:`log_map_region`), what the default map tabs draw of the
#: Earth in place of the whole world's (``/map/earth``, kept for custom layouts).
MAP_REGION_ENTITY = "/map/region"
#: Half sizes of the region around the pass, degrees of latitude and longitude.
MAP_REGION_HALF_DEG = (35.0, 60.0)
#: The map's zoom level (a 512 px wide panel spans about 90 deg of longitude).
MAP_ZOOM = 3.0


def map_region_outlines(look_at_deg: tuple, half_deg: tuple = MAP_REGION_HALF_DEG) -> dict:
    """The coastlines and borders of :func:`.earth.outlines` inside the box of ``half_deg``
    (latitude, longitude) around ``look_at_deg`` = (lat, lon) degrees, split where they leave
    it or cross the antimeridian: ``{"coastlines": [...], "borders": [...]}`` of (n, 2)."""
    la0, lo0 = look_at_deg
    out = {}
    for name, lines in outlines().items():
        kept = []
        for ln in lines:
            inside = ((np.abs(ln[:, 0] - la0) <= half_deg[0])
                      & (np.abs((ln[:, 1] - lo0 + 180.0) % 360.0 - 180.0) <= half_deg[1]))
            cuts = np.ones(len(ln), bool)           # True where a new piece may start
            cuts[1:] = (~inside[1:] | ~inside[:-1]
                        | (np.abs(np.diff(ln[:, 1])) > 180.0))
            starts = np.flatnonzero(cuts)
            for a, b in zip(starts, np.append(starts[1:], len(ln))):
                piece = ln[a:b][inside[a:b]]
                if len(piece) > 1:
                    kept.append(piece)
        out[name] = kept
    return out


def log_map_region(rec: rr.RecordingStream, look_at_deg: tuple | None) -> None:
    """Static coastlines and borders of the region around ``look_at_deg`` (the stations) under
    :data:`MAP_REGION_ENTITY`: Rerun 0.41's map view has no centre in the blueprint and centres
    on the span of what it draws, so the default map draws these (and the data) and opens over
    the pass. Without ``look_at_deg``, the whole world's outlines (the map opens on 0, 0)."""
    parts = (map_region_outlines(look_at_deg) if look_at_deg is not None else outlines())
    for name, color, width in (("coastlines", style.COASTLINE, 1.0),
                               ("borders", style.BORDER, 0.5)):
        rec.log(f"{MAP_REGION_ENTITY}/{name}", rr.GeoLineStrings(
            lat_lon=parts[name], colors=color, radii=rr.Radius.ui_points(width)), static=True)


def time_panel(playback_speed: float | None = None) -> rrb.TimePanel:
    """The time panel on :data:`TIMELINE` (Rerun would open on ``log_time``, where
    nothing is drawn). With ``playback_speed`` (sim seconds per second: the run's time scale)
    the viewer plays the recording from its start at that pace (a live stream: at the pace it
    comes in, waiting for more at its end); without, Rerun's default (a live stream follows its
    newest data, a file plays from the start in real time)."""
    if playback_speed is None:
        return rrb.TimePanel(timeline=TIMELINE, state="collapsed")
    return rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="playing",
                         playback_speed=float(playback_speed), loop_mode="off")


def default_blueprint(look_at_lat_deg: float | None = None,
                      look_at_lon_deg: float | None = None,
                      playback_speed: float | None = None) -> rrb.Blueprint:
    """3D globe (ECEF km), camera over (look_at_lat_deg, look_at_lon_deg) if given, over the
    legend | the map (the region around the stations, :func:`log_map_region`) over tabs of time
    series: CHSH S +- n sigma per link, QBER, coincidence rate, shadow area (with the expected
    area); the globe and the map each with a second tab showing the cells by pass probability
    instead of by verdict. The time panel: :func:`time_panel` (``playback_speed``)."""
    eye = None
    if look_at_lat_deg is not None and look_at_lon_deg is not None:
        la, lo = math.radians(look_at_lat_deg), math.radians(look_at_lon_deg)
        r = EYE_DISTANCE_RE * WGS84_A_M * style.SCENE_PER_M
        eye = rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, look_target=[0.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0],
            position=[r * math.cos(la) * math.cos(lo), r * math.cos(la) * math.sin(lo),
                      r * math.sin(la)])
    # Cities and the world's outlines stay off the map: it centres on the span of what it
    # draws (the tiles name places; the region's outlines stand in offline).
    off_map = ["- /map/cities", "- /map/earth/**"]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Tabs(
                    rrb.Spatial3DView(name="Earth (ECEF, km)", origin="/world", eye_controls=eye,
                                      contents=["$origin/**", "- /world/pass_probability/**"],
                                      line_grid=rrb.LineGrid3D(visible=False)),
                    # the tabulated engine's cells by pass probability, in place of the verdicts
                    rrb.Spatial3DView(name="Pass probability (globe)", origin="/world",
                                      eye_controls=eye, line_grid=rrb.LineGrid3D(visible=False),
                                      contents=["$origin/**", "- /world/shadows/**"]),
                ),
                # the legend in view from the start (its first lines are the colour key)
                rrb.TextDocumentView(name="Legend", origin=LEGEND_ENTITY),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.MapView(name="Map", origin="/map", zoom=MAP_ZOOM,
                                contents=["$origin/**", *off_map,
                                          "- /map/pass_probability/**"]),
                    rrb.MapView(name="Pass probability", origin="/map", zoom=MAP_ZOOM,
                                contents=["$origin/**", *off_map, "- /map/shadows/**"]),
                ),
                rrb.Tabs(
                    # series legends away from the data: S, rates and areas run high, QBER low
                    rrb.TimeSeriesView(name="CHSH S ± nσ", origin="/plots/s", plot_legend=LEGEND),
                    rrb.TimeSeriesView(name="QBER", origin="/plots/qber",
                                       plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.LeftTop)),
                    rrb.TimeSeriesView(name="Coincidence rate (Hz)", origin="/plots/rate",
                                       plot_legend=LEGEND),
                    rrb.TimeSeriesView(name="Shadow area (km²)", origin="/plots/shadow_area",
                                       plot_legend=LEGEND),
                ),
                row_shares=[3, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        time_panel(playback_speed),
        collapse_panels=False,
    )
