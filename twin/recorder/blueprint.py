"""The Rerun blueprint every recording carries: 3D cell, distance plots, text logs."""

from __future__ import annotations

import rerun.blueprint as rrb


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="cell", origin="/"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="separation vs protective distance", origin="/plots"),
                rrb.TextLogView(name="decisions", origin="/log/decisions"),
                rrb.TextLogView(name="events", origin="/log/events"),
                row_shares=[2, 1, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )
