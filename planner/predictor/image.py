"""Scenario images for the CNN predictor (000 Sec. III-B, Fig. 6).

A top view of a fixed square window around the product: finished tasks gray,
unfinished tasks black, the robot red and the task assigned to the human
blue, on white; 3 channels, ``size`` x ``size`` pixels (64 by default). The
window is centred on the mean task position of the product, so it does not
move during a run; +x points right and +y up. A robot outside the window is
drawn on its border along the ray from the centre, so its direction survives.

A top view cannot show the tool's height, while the human's comfort rule is
about the 3-D hand-to-tool distance: a tool hovering above the hand looks as
close as one beside it. That ambiguity is part of what the CNN cannot learn.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from planner.domain import CellState, Product
from planner.predictor.base import robot_position

WHITE = (255, 255, 255)
GRAY = (150, 150, 150)
BLACK = (0, 0, 0)
RED = (0, 0, 255)    # OpenCV colours are BGR
BLUE = (255, 0, 0)
_SHIFT = 4           # sub-pixel drawing: coordinates carry 4 fractional bits


@dataclass(frozen=True, slots=True)
class Window:
    """The top-view window: centre (world x, y), half width in metres, image size in pixels."""

    cx: float
    cy: float
    half_width: float = 0.32
    size: int = 64

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        s = self.size / (2 * self.half_width)
        return (x - self.cx + self.half_width) * s, (self.cy - y + self.half_width) * s


def product_window(product: Product, half_width: float = 0.32, size: int = 64) -> Window:
    xy = np.array([t.position[:2] for t in product.tasks], dtype=float)
    c = xy.mean(axis=0) if len(xy) else np.zeros(2)
    return Window(float(c[0]), float(c[1]), half_width, size)


def render(window: Window, tasks_xy: np.ndarray, done: np.ndarray, human_task: int,
           robot: tuple[float, ...]) -> np.ndarray:
    """Render one scenario image (uint8, size x size x 3).

    Args:
        window: The view.
        tasks_xy: (M, 2) task positions, world frame.
        done: (M,) bool, finished tasks.
        human_task: Index of the task assigned to the human.
        robot: Robot tool position (world x, y[, z]); only x and y are drawn.
    """
    n = window.size
    img = np.full((n, n, 3), 255, dtype=np.uint8)
    k = 1 << _SHIFT
    rx, ry = robot[0] - window.cx, robot[1] - window.cy
    lim = 0.95 * window.half_width
    m = max(abs(rx), abs(ry))
    if m > lim:  # keep the robot's bearing, on the border
        rx, ry = rx * lim / m, ry * lim / m
    px, py = window.pixel(window.cx + rx, window.cy + ry)
    cv2.circle(img, (round(px * k), round(py * k)), 3 * k, RED, -1, cv2.LINE_AA, _SHIFT)
    order = [i for i in range(len(tasks_xy)) if done[i] and i != human_task]
    order += [i for i in range(len(tasks_xy)) if not done[i] and i != human_task]
    for i in order:
        px, py = window.pixel(float(tasks_xy[i, 0]), float(tasks_xy[i, 1]))
        cv2.circle(img, (round(px * k), round(py * k)), 2 * k, GRAY if done[i] else BLACK, -1, cv2.LINE_AA, _SHIFT)
    px, py = window.pixel(float(tasks_xy[human_task, 0]), float(tasks_xy[human_task, 1]))
    cv2.circle(img, (round(px * k), round(py * k)), 2 * k, BLUE, -1, cv2.LINE_AA, _SHIFT)
    return img


def render_state(state: CellState, task_id: str, product: Product, window: Window | None = None) -> np.ndarray:
    """The scenario image of ``state`` when the human takes ``task_id``."""
    window = window or product_window(product)
    xy = np.array([t.position[:2] for t in product.tasks], dtype=float)
    # Gray: everything not still to do (done, or being done by the other worker).
    rem = set(state.remaining)
    done = np.array([t not in rem and t != task_id for t in product.ids], dtype=bool)
    r = robot_position(state, product)
    return render(window, xy, done, product.index(task_id), (r[0], r[1], r[2]))
