"""The viewer layout: the globe on the left; the map and the plots on the right."""

from __future__ import annotations

import math

import rerun.blueprint as rrb

from ..core.earth.geometry import WGS84_A_M
from . import style
from .legend import LEGEND_ENTITY

#: Where the plots' series legends sit.
LEGEND = rrb.PlotLegend(corner=rrb.Corner2D.LeftBottom)
#: Camera distance from the Earth's centre, Earth radii.
EYE_DISTANCE_RE = 3.2


def default_blueprint(look_at_lat_deg: float | None = None,
                      look_at_lon_deg: float | None = None) -> rrb.Blueprint:
    """3D globe (ECEF km), camera over (look_at_lat_deg, look_at_lon_deg) if given, | the map
    over tabs of time series: CHSH S +- n sigma per link, QBER, coincidence rate, shadow area
    (with the expected area); the globe and the map each with a second tab showing the cells
    by pass probability instead of by verdict."""
    eye = None
    if look_at_lat_deg is not None and look_at_lon_deg is not None:
        la, lo = math.radians(look_at_lat_deg), math.radians(look_at_lon_deg)
        r = EYE_DISTANCE_RE * WGS84_A_M * style.SCENE_PER_M
        eye = rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, look_target=[0.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0],
            position=[r * math.cos(la) * math.cos(lo), r * math.cos(la) * math.sin(lo),
                      r * math.sin(la)])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(
                rrb.Spatial3DView(name="Earth (ECEF, km)", origin="/world", eye_controls=eye,
                                  contents=["$origin/**", "- /world/pass_probability/**"],
                                  line_grid=rrb.LineGrid3D(visible=False)),
                # the tabulated engine's cells by pass probability, in place of the verdicts
                rrb.Spatial3DView(name="Pass probability (globe)", origin="/world",
                                  eye_controls=eye, line_grid=rrb.LineGrid3D(visible=False),
                                  contents=["$origin/**", "- /world/shadows/**"]),
            ),
            rrb.Vertical(
                # Cities stay off the map (it centres on what it shows; the tiles name places).
                rrb.Tabs(
                    rrb.MapView(name="Map", origin="/map", zoom=3.0,
                                contents=["$origin/**", "- /map/cities",
                                          "- /map/pass_probability/**"]),
                    rrb.MapView(name="Pass probability", origin="/map", zoom=3.0,
                                contents=["$origin/**", "- /map/cities", "- /map/shadows/**"]),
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
                    rrb.TextDocumentView(name="Legend", origin=LEGEND_ENTITY),
                ),
                row_shares=[3, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )
