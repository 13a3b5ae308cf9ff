"""Training data for ``cnn-v1``: the project's human-motion FMU labels random scenes.

Each sample is a random disassembly scene -- a task layout on the table, a
random set of finished tasks, the task the human is given and a robot
position (often close to the hand, so the comfort rule of 000 Sec. III-A
fires) -- rendered as a 000 Fig. 6 scenario image and labelled with the
direction sector of the stand-by move the FMU's hand makes after finishing
that task (its ``standby_direction`` output). The FMU is driven the way the
twin drives it: ``target``/``work_time``/``command = 1`` start the task,
``robot_x/y/z`` is the tool, ``hint_x/y`` is the twin's stand-by hint (unit
vector from the task to the mean of the unfinished tasks). So the predictor
learns the same human the twin simulates, noise and off-script moves
included.

One FMU instance -- the twin's own adapter, ``twin.core.components.human.HumanFMU``, on the FMU a run finds
(``fmu_path``) -- serves a whole data set; the hand speed parameter is raised
(it changes how long a reach takes, not where the hand stands by) so that a
sample costs a handful of FMU steps. Time is ``t = n * h`` on an integer
step counter.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrc_errors import UserError
from planner.predictor.base import COMFORT_DISTANCE, sector_of, standby_hint  # standby_hint: the twin's, re-exported
from planner.predictor.image import Window, hand_window, render
from planner.predictor.rule import rule_direction
from twin.core.components.human import Command, HumanFMU, HumanFMUError

STEP = 0.05           # s, FMU communication step
DATA_HAND_SPEED = 2.0  # m/s, only shortens the reach
DATA_WORK_TIME = 0.1   # s
MAX_STEPS = 400


class DataError(UserError):
    """The FMU is missing or does not expose the variables the generator needs."""


@dataclass(frozen=True)
class Scene:
    """One random scene: task positions (M, 3), finished flags, the human's task, the tool position."""

    tasks: np.ndarray
    done: np.ndarray
    human_task: int
    robot: np.ndarray

    def window(self, half_width: float = 0.32, size: int = 64) -> Window:
        return hand_window(tuple(self.tasks[self.human_task]), half_width, size)

    def unfinished_xy(self) -> np.ndarray:
        keep = ~self.done
        keep[self.human_task] = False
        return self.tasks[keep, :2]


@dataclass
class Dataset:
    images: np.ndarray      # (N, S, S, 3) uint8
    labels: np.ndarray      # (N,) int64, FMU stand-by sector
    rule_labels: np.ndarray  # (N,) int64, rule-v1's sector (-1: rule-v1 predicts no move)
    intended: np.ndarray    # (N,) int64, the FMU's intended sector before noise
    offscript: np.ndarray   # (N,) bool


def random_scene(rng: np.random.Generator) -> Scene:
    """A random layout on the table, random progress and a robot that is often close to the hand."""
    m = int(rng.integers(3, 17))
    c = np.array([rng.uniform(0.35, 0.60), rng.uniform(-0.20, 0.25)])
    if rng.random() < 0.4:  # modules: 2-3 clusters
        k = int(rng.integers(2, 4))
        centres = c + rng.uniform(-0.10, 0.10, size=(k, 2))
        xy = centres[rng.integers(0, k, size=m)] + rng.uniform(-0.03, 0.03, size=(m, 2))
    else:
        s = rng.uniform(0.03, 0.15)
        xy = c + rng.uniform(-s, s, size=(m, 2))
    z = rng.uniform(0.0, 0.10) + rng.uniform(0.0, 0.03, size=m)
    tasks = np.column_stack([xy, z])
    done = rng.random(m) < rng.uniform(0.0, 0.95)
    todo = np.flatnonzero(~done)
    if len(todo) == 0:
        done[int(rng.integers(m))] = False
        todo = np.flatnonzero(~done)
    h = int(todo[rng.integers(len(todo))])
    u = rng.random()
    if u < 0.4:  # near the hand, either side of the comfort distance
        ang = rng.uniform(-math.pi, math.pi)
        d = rng.uniform(0.03, 0.35)
        robot = tasks[h] + np.array([d * math.cos(ang), d * math.sin(ang), rng.uniform(0.0, 0.25)])
    elif u < 0.7:  # at another task (the robot stays at the task it finished)
        robot = tasks[int(rng.integers(m))] + np.array([0.0, 0.0, rng.uniform(0.0, 0.15)])
    else:
        robot = np.array([rng.uniform(0.05, 0.75), rng.uniform(-0.5, 0.5), rng.uniform(0.05, 0.40)])
    return Scene(tasks, done, h, robot)


def rule_sector(scene: Scene, comfort_distance: float = COMFORT_DISTANCE) -> int:
    """rule-v1's sector for a scene (-1 when it predicts no move)."""
    p = tuple(float(v) for v in scene.tasks[scene.human_task])
    ang = rule_direction(p, tuple(float(v) for v in scene.robot),
                         [tuple(map(float, q)) for q in scene.unfinished_xy()], comfort_distance)
    return -1 if ang is None else sector_of(ang)


class FMUHuman:
    """The human-motion FMU through the twin's own adapter (:class:`twin.core.components.human.HumanFMU`), one stand-by move
    per call.

    Args:
        fmu: The ``.fmu`` file; default the one a run uses (:func:`twin.core.components.human.fmu_path`).
        seed: The FMU's ``seed`` parameter.

    Raises:
        DataError: no FMU found, or one the adapter refuses (built before the body model...).
    """

    def __init__(self, fmu: Path | str | None = None, seed: int = 0) -> None:
        if fmu is not None and not Path(fmu).is_file():
            raise DataError(f"{fmu}: human-motion FMU not found (build it with `make fmu`)")
        try:
            self.fmu = HumanFMU(fmu, "human_data", {"seed": int(seed), "hand_speed": DATA_HAND_SPEED})
        except HumanFMUError as exc:
            raise DataError(str(exc)) from exc
        self.n = 0

    def standby(self, target: np.ndarray, robot: np.ndarray, hint: tuple[float, float]) -> dict[str, float]:
        """Do one task at ``target`` and return the FMU's stand-by outputs after it."""
        count0 = self.fmu.outputs().standby_count
        self.fmu.set_inputs(robot_x=robot[0], robot_y=robot[1], robot_z=robot[2], hint_x=hint[0], hint_y=hint[1],
                            condition=0, work_time=DATA_WORK_TIME, target_x=target[0], target_y=target[1],
                            target_z=target[2], command=Command.WORK)
        for _ in range(MAX_STEPS):
            self.fmu.do_step(self.n * STEP, STEP)
            self.n += 1
            out = self.fmu.outputs()
            if out.standby_count != count0:
                break
        else:
            raise DataError("the FMU hand never finished the task")
        return {"direction": out.standby_direction, "x": out.standby_x, "y": out.standby_y,
                "intended": out.standby_intended, "offscript": bool(out.standby_offscript)}

    def close(self) -> None:
        self.fmu.terminate()


def generate(n: int, seed: int, fmu: Path | str | None = None, *, size: int = 64, half_width: float = 0.32,
             progress: Callable[[int], None] | None = None) -> Dataset:
    """``n`` labelled scenario images from seeded random scenes (deterministic for a seed); ``fmu`` default: the
    one a run uses (:func:`twin.core.components.human.fmu_path`)."""
    rng = np.random.default_rng(seed)
    human = FMUHuman(fmu, seed=int(rng.integers(1, 2**31 - 1)))
    images = np.empty((n, size, size, 3), dtype=np.uint8)
    labels = np.empty(n, dtype=np.int64)
    rules = np.empty(n, dtype=np.int64)
    intended = np.empty(n, dtype=np.int64)
    offscript = np.empty(n, dtype=bool)
    try:
        for i in range(n):
            sc = random_scene(rng)
            p = sc.tasks[sc.human_task]
            out = human.standby(p, sc.robot, standby_hint(p[:2], sc.unfinished_xy()))
            images[i] = render(sc.window(half_width, size), sc.tasks, sc.done, sc.human_task,
                               tuple(float(v) for v in sc.robot))
            labels[i] = out["direction"]
            rules[i] = rule_sector(sc)
            intended[i] = out["intended"]
            offscript[i] = out["offscript"]
            if progress is not None:
                progress(i + 1)
    finally:
        human.close()
    return Dataset(images, labels, rules, intended, offscript)
