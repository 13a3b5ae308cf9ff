"""The human-behaviour predictor contract and the geometry every predictor shares.

A predictor answers one question (000 Sec. III): where will the human's hand
stand by after finishing ``task_id``? The answer is a ``Prediction`` with the
stand-by position, the direction sector of the move (000 Fig. 5b) and, for
learned predictors, the probability of each sector.

Direction sectors: sector ``k`` covers ``[k*45 - 22.5, k*45 + 22.5)`` degrees
counter-clockwise from world +x, so sector 0 is +x, 2 is +y, 4 is -x, 6 is -y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from planner.domain import CellState, Product, Vec3

N_SECTORS = 8
SECTOR_DEG = 360.0 / N_SECTORS

# The human-motion FMU's defaults (fmus/human_motion/model.c): how far the
# hand backs off from a finished task, and how close (3-D, hand to tool) the
# robot may be before the human moves away from it instead of towards the
# unfinished work (000 Sec. III-A).
STANDBY_DISTANCE = 0.08
COMFORT_DISTANCE = 0.30


@dataclass(frozen=True, slots=True)
class Prediction:
    """Predicted hand stand-by after a task.

    Attributes:
        position: Predicted stand-by position (world frame, metres).
        direction: Sector index 0..7 of the move, ``None`` when the hand stays put.
        probs: Probability of each sector (learned predictors), else ``None``.
    """

    position: Vec3
    direction: int | None = None
    probs: tuple[float, ...] | None = None


@runtime_checkable
class HumanPredictor(Protocol):
    """Predicts the human's stand-by position after a task.

    ``state`` is the cell when the human takes ``task_id`` (the round that
    assigns it): the robot is at ``state.workers['robot'].position`` and the
    tasks of ``state.remaining`` other than ``task_id`` are the unfinished
    ones (a task another worker is doing counts as finished, as it does in the
    twin's stand-by hint).
    """

    id: str

    def predict(self, state: CellState, task_id: str, product: Product) -> Prediction: ...


def sector_of(angle_rad: float) -> int:
    """Sector index of a direction angle (radians, CCW from +x)."""
    deg = math.degrees(angle_rad) % 360.0
    return int(((deg + SECTOR_DEG / 2) // SECTOR_DEG) % N_SECTORS)


def sector_angle(k: int) -> float:
    """Centre angle of sector ``k`` in radians."""
    return math.radians(k * SECTOR_DEG)


def offset(position: Vec3, angle_rad: float, distance: float) -> Vec3:
    """``position`` moved ``distance`` in the horizontal direction ``angle_rad``."""
    return (position[0] + distance * math.cos(angle_rad), position[1] + distance * math.sin(angle_rad), position[2])


def standby_hint(task_xy, unfinished_xy) -> tuple[float, float]:
    """The twin's stand-by hint to the human FMU (000 Sec. III-A Case II): the unit vector from the task to the
    mean of the unfinished tasks, ``(0, 0)`` with none left or the mean on the task.

    Args:
        task_xy: The finished task's ``(x, y)`` (a numpy array).
        unfinished_xy: The unfinished tasks' ``(x, y)``, shape ``(n, 2)`` (a numpy array).
    """
    if len(unfinished_xy) == 0:
        return (0.0, 0.0)
    m = unfinished_xy.mean(axis=0) - task_xy
    n = math.hypot(float(m[0]), float(m[1]))
    return (float(m[0] / n), float(m[1] / n)) if n > 1e-9 else (0.0, 0.0)


def unfinished(state: CellState, task_id: str, product: Product) -> list[str]:
    """Tasks still to do once ``task_id`` is finished, in ``state.remaining`` order."""
    return [t for t in state.remaining if t != task_id]


def robot_position(state: CellState, product: Product) -> Vec3:
    ws = state.workers.get("robot")
    return ws.position if ws is not None else product.cell.robot_start


class NonePredictor:
    """``none``: the hand stays at the task it finished (000 without prediction)."""

    id = "none"

    def predict(self, state: CellState, task_id: str, product: Product) -> Prediction:
        return Prediction(product.task(task_id).position, None, None)
