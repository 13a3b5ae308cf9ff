"""Scenario images for the CNN predictor (000 Sec. III-B, Fig. 6).

A top view around the task assigned to the human: finished tasks gray,
unfinished tasks black, the robot red and the human's task blue, on white;
3 channels, ``size`` x ``size`` pixels (64 by default, 1 cm per pixel for the
default half width of 0.32 m); +x points right and +y up.

Reading of Fig. 6: the paper does not say where the view is. It is centred
on the human's task, so the hand is always the middle pixel: the stand-by
rules (000 Sec. III-A) are about where things lie *relative to the hand*,
and a robot within the comfort distance (0.30 m) is then always in view.
Anything beyond the window is drawn on its border along the ray from the
hand, so its direction survives. Dots are drawn finished, unfinished,
robot, human's task, each over the previous ones: the robot's disc is never
cut by the tasks around it (its centre and shade stay readable), and the
blue dot is never hidden.

A plain top view cannot show the tool's height, while the human's comfort
rule is about the 3-D hand-to-tool distance: a tool hovering 20 cm above the
hand would look as close as one beside it. So the robot's red carries the
third dimension as its saturation: full red (BGR 0, 0, 255) when the tool is
level with the human's task, fading linearly to pale red (200, 200, 255) at
``HEIGHT_RANGE`` (0.30 m, the comfort distance) and above, where no height
can bring it within the comfort distance any more. Red stays the only
colour with R > G = B, so the kinds of dot remain apart.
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
HEIGHT_RANGE = 0.30  # m, vertical tool-to-task gap shown by the robot's shade
TASK_RADIUS = 2.0    # px, dot radii
ROBOT_RADIUS = 3.0   # px
PALE = 200           # G = B of the robot's red at HEIGHT_RANGE and above


def robot_colour(height: float) -> tuple[int, int, int]:
    """BGR of the robot dot for a tool ``height`` metres above (or below) the human's task."""
    k = round(PALE * min(abs(height) / HEIGHT_RANGE, 1.0))
    return (k, k, 255)


@dataclass(frozen=True, slots=True)
class Window:
    """The top-view window: centre (world x, y), half width in metres, image size in pixels."""

    cx: float
    cy: float
    half_width: float = 0.32
    size: int = 64

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        """Image coordinates (column, row) of a world point; pixel centres are whole numbers.

        The window's centre is the corner shared by the four middle pixels (31.5, 31.5
        for 64 px), so mirroring an image mirrors the scene about the centre exactly.
        """
        s = self.size / (2 * self.half_width)
        return (x - self.cx + self.half_width) * s - 0.5, (self.cy - y + self.half_width) * s - 0.5


def hand_window(position: tuple[float, ...], half_width: float = 0.32, size: int = 64) -> Window:
    """The view centred on the human's task: the hand is the middle of every image."""
    return Window(float(position[0]), float(position[1]), half_width, size)


def _inside(window: Window, x: float, y: float) -> tuple[float, float]:
    """``(x, y)``, or where the ray from the window's centre towards it leaves the drawable square."""
    dx, dy = x - window.cx, y - window.cy
    lim = 0.95 * window.half_width
    m = max(abs(dx), abs(dy))
    if m > lim:
        dx, dy = dx * lim / m, dy * lim / m
    return window.cx + dx, window.cy + dy


def render(window: Window, tasks: np.ndarray, done: np.ndarray, human_task: int,
           robot: tuple[float, ...]) -> np.ndarray:
    """Render one scenario image (uint8, size x size x 3).

    Args:
        window: The view.
        tasks: (M, 3) task positions, world frame ((M, 2) when heights are unknown: all level).
        done: (M,) bool, finished tasks.
        human_task: Index of the task assigned to the human.
        robot: Robot tool position (world x, y[, z]); x and y place the dot, the height
            above the human's task sets its shade (``robot_colour``).
    """
    n = window.size
    tasks_xy = tasks[:, :2]
    hand_z = float(tasks[human_task, 2]) if tasks.shape[1] > 2 else 0.0
    height = float(robot[2]) - hand_z if len(robot) > 2 else 0.0
    img = np.full((n, n, 3), 255, dtype=np.uint8)
    k = 1 << _SHIFT

    def dot(x: float, y: float, radius: float, colour: tuple[int, int, int]) -> None:
        px, py = window.pixel(*_inside(window, x, y))
        cv2.circle(img, (round(px * k), round(py * k)), round(radius * k), colour, -1, cv2.LINE_AA, _SHIFT)

    for i in [i for i in range(len(tasks_xy)) if done[i] and i != human_task]:
        dot(float(tasks_xy[i, 0]), float(tasks_xy[i, 1]), TASK_RADIUS, GRAY)
    for i in [i for i in range(len(tasks_xy)) if not done[i] and i != human_task]:
        dot(float(tasks_xy[i, 0]), float(tasks_xy[i, 1]), TASK_RADIUS, BLACK)
    dot(robot[0], robot[1], ROBOT_RADIUS, robot_colour(height))
    dot(float(tasks_xy[human_task, 0]), float(tasks_xy[human_task, 1]), TASK_RADIUS, BLUE)
    return img


def render_state(state: CellState, task_id: str, product: Product, half_width: float = 0.32,
                 size: int = 64) -> np.ndarray:
    """The scenario image of ``state`` when the human takes ``task_id`` (centred on that task)."""
    window = hand_window(product.task(task_id).position, half_width, size)
    xyz = np.array([t.position[:3] for t in product.tasks], dtype=float)
    # Gray: everything not still to do (done, or being done by the other worker).
    rem = set(state.remaining)
    done = np.array([t not in rem and t != task_id for t in product.ids], dtype=bool)
    r = robot_position(state, product)
    return render(window, xyz, done, product.index(task_id), (r[0], r[1], r[2]))
