"""The Rerun blueprint every recording carries: the 3D cell beside the distance plots and the text logs."""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

Vec3 = Sequence[float]


def cell_camera(boxes: Sequence[dict], robot_base: Vec3) -> tuple[list[float], list[float]]:
    """An eye ``(position, look_target)`` that frames the whole cell: table, product fixture, arm, operator.

    The target is midway between the robot's base and the product, a little above the table top; the eye
    stands off the operator's side of the table (+x, -y) and above it, at a distance that scales with the
    table, so the arm does not fill the view.
    """
    table = next((b for b in boxes if b["name"] == "table"), None)
    product = next((b for b in boxes if b["name"] == "product_outline"), None)
    top = table["centre"][2] + table["half_size"][2] if table else 0.0
    pc = product["centre"] if product else list(robot_base)
    target = [(robot_base[0] + pc[0]) / 2, (robot_base[1] + pc[1]) / 2, top + 0.15]
    scale = max(table["half_size"][0], table["half_size"][1]) / 0.6 if table else 1.0
    eye = [target[0] + 0.55 * scale, target[1] - 1.45 * scale, target[2] + 0.95 * scale]
    return eye, target


def blueprint(camera: tuple[Vec3, Vec3] | None = None) -> rrb.Blueprint:
    eye = None
    if camera is not None:
        eye = rrb.EyeControls3D(position=list(camera[0]), look_target=list(camera[1]), eye_up=[0.0, 0.0, 1.0],
                                kind=rrb.Eye3DKind.Orbital)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="cell", origin="/", contents=["+ /**", "- /plots/**", "- /log/**",
                                                                   "- /ur5/collision_geometries/**"],
                              eye_controls=eye),
            rrb.Vertical(
                rrb.TimeSeriesView(name="separation vs protective distance", origin="/plots"),
                rrb.TextLogView(name="decisions", origin="/log/decisions"),
                rrb.TextLogView(name="events", origin="/log/events"),
                row_shares=[2, 1, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )
