"""The viewer layout: the globe on the left; the map and the plots on the right."""

from __future__ import annotations

import rerun.blueprint as rrb


def default_blueprint() -> rrb.Blueprint:
    """3D globe (ECEF km) | map over [S per link; QBER; coincidence rate; shadow area]."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="Earth (ECEF, km)", origin="/world"),
            rrb.Vertical(
                rrb.MapView(name="Map", origin="/map", zoom=2.0),
                rrb.Tabs(
                    rrb.TimeSeriesView(name="CHSH S ± nσ", origin="/plots/s"),
                    rrb.TimeSeriesView(name="QBER", origin="/plots/qber"),
                    rrb.TimeSeriesView(name="Coincidence rate (Hz)", origin="/plots/rate"),
                    rrb.TimeSeriesView(name="Shadow area (km²)", origin="/plots/shadow_area"),
                ),
                row_shares=[3, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
