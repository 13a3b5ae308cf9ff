"""``rule-v1``: the movement-intention rules of 000 Sec. III-A.

1. Comfort: when the robot is closer than the comfort distance to the task
   the human just finished, the hand moves away from it -- the angle of the
   robot seen from the task plus pi (000 Sec. III-A, Case I / Fig. 3).
2. Otherwise the hand moves towards the unfinished work: the mean direction
   from the finished task to every unfinished task (000 Sec. III-A, Case II /
   Fig. 5a).

Reading: the paper averages the angles themselves; averaging raw angles
breaks across the +-pi seam (the mean of 170 and -170 degrees would point
at 0), so the mean direction is taken as the angle of the sum of unit
vectors (the circular mean), which equals the paper's mean whenever the
angles do not straddle the seam. Distances are horizontal (top view), as in
the paper's figures, the comfort distance is 3-D hand-to-tool like the human
FMU's. With nothing left to do, or the unit vectors cancelling
out, the hand stays at the task.
"""

from __future__ import annotations

import math

from planner.domain import CellState, Product
from planner.predictor.base import (
    COMFORT_DISTANCE,
    STANDBY_DISTANCE,
    Prediction,
    offset,
    robot_position,
    sector_of,
    unfinished,
)


def rule_direction(task: tuple[float, ...], robot: tuple[float, ...],
                   others_xy: list[tuple[float, float]], comfort_distance: float) -> float | None:
    """Direction angle (radians) of the stand-by move, or ``None`` to stay.

    ``task`` and ``robot`` are 3-D positions (closeness is measured in 3-D, as
    the human FMU does); the directions are horizontal.
    """
    dx, dy = robot[0] - task[0], robot[1] - task[1]
    if math.dist(task, robot) < comfort_distance and math.hypot(dx, dy) > 1e-9:
        return math.atan2(dy, dx) + math.pi  # 000 Sec. III-A: robot angle + pi
    sx = sy = 0.0
    for ox, oy in others_xy:
        ux, uy = ox - task[0], oy - task[1]
        n = math.hypot(ux, uy)
        if n > 1e-9:
            sx += ux / n
            sy += uy / n
    if math.hypot(sx, sy) < 1e-9:
        return None
    return math.atan2(sy, sx)  # 000 Sec. III-A: mean direction of the unfinished tasks


class RulePredictor:
    """Rule-based predictor with the human FMU's stand-by and comfort distances."""

    id = "rule-v1"

    def __init__(self, standby_distance: float = STANDBY_DISTANCE, comfort_distance: float = COMFORT_DISTANCE):
        self.standby_distance = standby_distance
        self.comfort_distance = comfort_distance

    def predict(self, state: CellState, task_id: str, product: Product) -> Prediction:
        p = product.task(task_id).position
        r = robot_position(state, product)
        others = [product.task(t).position[:2] for t in unfinished(state, task_id, product)]
        ang = rule_direction(p, r, others, self.comfort_distance)
        if ang is None:
            return Prediction(p, None, None)
        return Prediction(offset(p, ang, self.standby_distance), sector_of(ang), None)
