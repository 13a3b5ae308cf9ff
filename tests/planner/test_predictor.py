"""Predictors of 000 Sec. III: the interface, sectors, rule-v1, the scenario images."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.domain import CellState, Product, Task, WorkerState
from planner.predictor import KNOWN, PredictorError, make_predictor
from planner.predictor.base import COMFORT_DISTANCE, STANDBY_DISTANCE, Prediction, sector_angle, sector_of
from planner.predictor.image import (
    BLACK,
    BLUE,
    GRAY,
    PALE,
    RED,
    Window,
    hand_window,
    render,
    render_state,
    robot_colour,
)
from planner.predictor.rule import rule_direction
from twin.apps.predictor_data import DataError, FMUHuman, Scene, random_scene, rule_sector, standby_hint
from twin.core.scenario import load


def test_sectors_follow_000_fig_5b() -> None:
    deg = math.radians
    assert [sector_of(deg(a)) for a in (0, 22.4, 22.5, 90, 180, 270, 337.5, -22.5, -22.6, 359.9)] == \
        [0, 0, 1, 2, 4, 6, 0, 0, 7, 0]
    for k in range(8):
        assert sector_of(sector_angle(k)) == k


def test_unknown_predictor_lists_the_known_ones() -> None:
    with pytest.raises(PredictorError, match="unknown predictor 'oracle'; known: none, rule-v1, cnn-v1"):
        make_predictor("oracle")
    assert KNOWN == ("none", "rule-v1", "cnn-v1")


def _product(*xy: tuple[float, float]) -> Product:
    return Product("p", tuple(Task(str(i), str(i), "screw", (x, y, 0.05)) for i, (x, y) in enumerate(xy)))


def _state(product: Product, done: set[str], robot: tuple[float, float, float]) -> CellState:
    return CellState(t=0.0, done=frozenset(done), remaining=tuple(t for t in product.ids if t not in done),
                     workers={"human": WorkerState(False, (0.8, 0.0, 0.1)), "robot": WorkerState(False, robot)})


def test_none_stays_at_the_task() -> None:
    p = _product((0.5, 0.0), (0.6, 0.1))
    pred = make_predictor("none").predict(_state(p, set(), (0.0, 0.0, 0.3)), "0", p)
    assert pred == Prediction((0.5, 0.0, 0.05), None, None)


def test_rule_moves_away_from_a_close_robot() -> None:
    """000 Case I: robot angle + pi."""
    p = _product((0.5, 0.0), (0.6, 0.0))
    robot = (0.5, -0.1, 0.1)  # 0.11 m away (3-D), below the comfort distance
    pred = make_predictor("rule-v1").predict(_state(p, set(), robot), "0", p)
    assert pred.direction == 2  # +y, straight away from the robot at -y
    assert pred.position == pytest.approx((0.5, STANDBY_DISTANCE, 0.05))


def test_rule_heads_for_the_mean_direction_of_unfinished_tasks() -> None:
    """000 Case II / Fig. 5a: mean direction from the finished task to the unfinished ones."""
    p = _product((0.5, 0.0), (0.6, 0.0), (0.5, 0.1), (0.4, -0.2))
    far = (0.0, -0.5, 0.3)
    rule = make_predictor("rule-v1")
    pred = rule.predict(_state(p, {"3"}, far), "0", p)  # unfinished 1 (+x) and 2 (+y): mean 45 deg
    assert pred.direction == 1
    assert pred.position == pytest.approx((0.5 + STANDBY_DISTANCE / math.sqrt(2), STANDBY_DISTANCE / math.sqrt(2),
                                           0.05))
    # Across the +-pi seam the circular mean points at pi, not at 0.
    q = _product((0.5, 0.0), (0.4, 0.0176), (0.4, -0.0176))
    assert rule.predict(_state(q, set(), far), "0", q).direction == 4
    # Nothing left: the hand stays.
    assert rule.predict(_state(p, {"1", "2", "3"}, far), "0", p) == Prediction((0.5, 0.0, 0.05), None, None)


def test_rule_comfort_distance_is_3d() -> None:
    above = rule_direction((0.5, 0.0, 0.0), (0.5, -0.1, 0.35), [(0.6, 0.0)], COMFORT_DISTANCE)
    assert above == pytest.approx(0.0)  # 0.36 m away in 3-D: not close, head for the task at +x
    near = rule_direction((0.5, 0.0, 0.0), (0.5, -0.1, 0.2), [(0.6, 0.0)], COMFORT_DISTANCE)
    assert near == pytest.approx(math.pi / 2)


def test_rule_matches_the_fmu_where_000_readings_coincide(built_fmu) -> None:
    """With one unfinished task the twin's hint and 000's mean direction agree: rule-v1 = FMU's intended sector."""
    rng = np.random.default_rng(3)
    human = FMUHuman(built_fmu, seed=5)
    try:
        n = 0
        for _ in range(400):
            sc = random_scene(rng)
            todo = np.flatnonzero(~sc.done)
            others = [i for i in todo if i != sc.human_task]
            if len(others) != 1:
                done = np.ones(len(sc.done), dtype=bool)
                done[sc.human_task] = False
                done[(sc.human_task + 1) % len(done)] = False
                sc = Scene(sc.tasks, done, sc.human_task, sc.robot)
            p = sc.tasks[sc.human_task]
            if np.linalg.norm(sc.unfinished_xy()[0] - p[:2]) < 1e-6:
                continue
            out = human.standby(p, sc.robot, standby_hint(p[:2], sc.unfinished_xy()))
            assert rule_sector(sc) == out["intended"]
            n += 1
        assert n > 300
    finally:
        human.close()


def test_standby_hint_is_one_formula() -> None:
    """The twin's hint (planner.predictor.base) is the one that labels the training data (twin.apps.predictor_data)."""
    from planner.predictor import base

    assert standby_hint is base.standby_hint
    assert standby_hint(np.array([0.5, 0.0]), np.array([[0.5, 0.3], [0.5, 0.1]])) == (0.0, 1.0)
    assert standby_hint(np.array([0.5, 0.0]), np.empty((0, 2))) == (0.0, 0.0)
    assert standby_hint(np.array([0.5, 0.0]), np.array([[0.4, 0.0], [0.6, 0.0]])) == (0.0, 0.0)


def test_data_fmu_missing_is_one_line(tmp_path) -> None:
    with pytest.raises(DataError, match="human-motion FMU not found"):
        FMUHuman(tmp_path / "none.fmu")


def test_images_follow_000_fig_6() -> None:
    product = load("hdd").product
    state = CellState(t=0.0, done=frozenset({"7", "8"}), remaining=tuple(t for t in product.ids if t not in "78"),
                      workers={"human": WorkerState(False, (0.8, 0.0, 0.1)),
                               "robot": WorkerState(False, (0.2, -0.6, 0.3))})
    img = render_state(state, "12", product)
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    w = hand_window(product.task("12").position)
    assert w.pixel(*product.task("12").position[:2]) == (31.5, 31.5)  # the hand is the middle of the view

    def at(tid: str) -> tuple[int, ...]:
        x, y = w.pixel(*product.task(tid).position[:2])
        return tuple(int(v) for v in img[int(y), int(x)])

    assert at("12") == BLUE
    assert at("9") == BLACK or at("9") == BLUE  # neighbours may overlap at 1 cm per pixel
    # The robot is outside the window: drawn on the border, towards it (left and down of the hand).
    red = np.argwhere((img[:, :, 2] > 200) & (img[:, :, 0] < 220) & (img[:, :, 0] == img[:, :, 1]) &
                      (img[:, :, 0] < img[:, :, 2] - 30))
    assert len(red) > 0
    cy, cx = red.mean(axis=0)
    t12 = product.task("12").position
    assert cx < 31.5 and cy > 31.5
    assert min(cx, 63 - cy) < 6
    assert math.atan2(31.5 - cy, cx - 31.5) == pytest.approx(math.atan2(-0.6 - t12[1], 0.2 - t12[0]), abs=0.08)
    # Gray for finished tasks, on a synthetic layout without overlaps; a level tool is full red.
    win = Window(0.0, 0.0)
    xy = np.array([[-0.2, 0.0, 0.05], [0.0, 0.0, 0.05], [0.2, 0.1, 0.05]])
    img = render(win, xy, np.array([True, False, False]), 2, (0.0, -0.2, 0.05))
    px = [tuple(int(v) for v in img[int(win.pixel(*q[:2])[1]), int(win.pixel(*q[:2])[0])]) for q in xy]
    assert px == [GRAY, BLACK, BLUE]
    rx, ry = win.pixel(0.0, -0.2)
    assert tuple(int(v) for v in img[int(ry), int(rx)]) == RED


def test_robot_shade_shows_the_tool_height_above_the_hand() -> None:
    """The comfort rule is 3-D: the same top-view spot reads differently with the tool 5 or 25 cm up."""
    assert robot_colour(0.0) == RED and robot_colour(-0.0) == RED
    assert robot_colour(0.3) == robot_colour(0.9) == (PALE, PALE, 255)
    shades = [robot_colour(h)[0] for h in (0.0, 0.05, 0.1, 0.2, 0.29)]
    assert shades == sorted(shades) and len(set(shades)) == len(shades)
    assert robot_colour(-0.1) == robot_colour(0.1)  # below the hand counts like above
    win = Window(0.0, 0.0)
    tasks = np.array([[0.0, 0.0, 0.1], [0.1, 0.1, 0.0]])
    low = render(win, tasks, np.array([False, False]), 0, (0.2, 0.0, 0.12))
    high = render(win, tasks, np.array([False, False]), 0, (0.2, 0.0, 0.35))
    rx, ry = (int(v) for v in win.pixel(0.2, 0.0))
    assert tuple(int(v) for v in low[ry, rx]) == robot_colour(0.02)
    assert tuple(int(v) for v in high[ry, rx]) == robot_colour(0.25)
    assert (low != high).any() and (low[:, :40] == high[:, :40]).all()  # only the robot's dot differs
