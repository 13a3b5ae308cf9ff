"""Pinocchio IK: seeded properties over the working area, result codes, reachability."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.core.cell.checks import check_reachability
from twin.core.cell.kinematics import WORKING_RANGES, Kinematics
from twin.core.scenario import load


@pytest.fixture(scope="module")
def kin():
    return Kinematics()


def _targets(n: int, seed: int) -> np.ndarray:
    """Points over the table in front of the robot, product height and above."""
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(0.25, 0.65, n), rng.uniform(-0.35, 0.35, n), rng.uniform(0.01, 0.35, n)]
    )


def test_ik_converges_within_the_envelope_for_random_reachable_targets(kin):
    q_now = kin.home.copy()
    for target in _targets(40, seed=3):
        r = kin.solve_down(target, q_now, seed=1)
        assert r.status == "ok", target
        assert kin.within_ranges(r.q)
        assert np.all(r.q >= WORKING_RANGES[:, 0]) and np.all(r.q <= WORKING_RANGES[:, 1])
        p, rot = kin.tcp_pose(r.q)
        assert np.linalg.norm(p - target) < 1e-5
        assert rot[:, 2] @ [0, 0, -1] > np.cos(1e-5)
        q_now = r.q


def test_ik_picks_the_solution_closest_to_the_current_configuration(kin):
    target = np.array([0.45, 0.1, 0.1])
    near = kin.solve_down(target, kin.home, seed=0)
    # Seeds from far away land on other branches; none beats the one near home.
    for seed in range(5):
        r = kin.solve_down(target, kin.home, seed=seed, starts=8)
        assert np.linalg.norm(r.q - kin.home) <= np.linalg.norm(near.q - kin.home) + 1e-9


def test_ik_keeps_the_free_tool_rotation_of_the_current_configuration(kin):
    q_now = kin.home.copy()
    q_now[5] = 2.5  # screwdriver turned about its own axis
    r = kin.solve_down([0.4, -0.1, 0.08], q_now, seed=0)
    assert r.ok and abs(r.q[5] - 2.5) < 0.1
    r_home = kin.solve_down([0.4, -0.1, 0.08], kin.home, seed=0)
    assert abs(r_home.q[5]) < 0.1


def test_ik_is_deterministic_under_a_seed(kin):
    a = kin.solve_down([0.5, -0.2, 0.05], seed=11, starts=6)
    b = kin.solve_down([0.5, -0.2, 0.05], seed=11, starts=6)
    assert np.array_equal(a.q, b.q)


def test_ik_reports_status_instead_of_raising(kin):
    assert kin.solve_down([2.0, 0.0, 0.1]).status == "unreachable"
    # Below the table top, only an elbow-down (lift > 0) pose gets there.
    r = kin.solve_down([0.3, 0.0, -0.5])
    assert r.status == "limit"
    assert not kin.within_ranges(r.q)


def test_straight_line_samples_stay_on_the_line(kin):
    start = kin.solve_down([0.45, 0.0, 0.2], kin.home).q
    status, qs = kin.line(start, np.array([0.45, 0.0, 0.03]))
    assert status == "ok" and len(qs) >= 17
    pts = np.array([kin.tcp_position(q) for q in qs])
    assert np.allclose(pts[:, :2], [0.45, 0.0], atol=1e-6)
    assert np.all(np.diff(pts[:, 2]) < 0)


def test_shipped_scenarios_are_reachable():
    for name in ("toybox", "hdd"):
        assert check_reachability(load(name).product) == [], name


def test_reachability_names_the_task_it_cannot_reach():
    product = load("hdd").product
    far = dataclasses.replace(product.tasks[3], position=(1.6, 0.0, 0.05))
    tasks = product.tasks[:3] + (far,) + product.tasks[4:]
    # A working range that admits the far task: the robot may do it (planner.rules), so it must reach it.
    cell = dataclasses.replace(product.cell, working_range=(0.0, 2.0))
    lines = check_reachability(dataclasses.replace(product, tasks=tasks, cell=cell))
    assert len(lines) == 1
    assert f"task {far.id} ({far.name})" in lines[0] and "unreachable" in lines[0]


def test_reachability_skips_tasks_the_robot_may_not_do():
    product = load("toybox").product
    rusted_far = dataclasses.replace(product.tasks[0], position=(1.6, 0.0, 0.05), condition="rusted")
    assert check_reachability(dataclasses.replace(product, tasks=(rusted_far,) + product.tasks[1:])) == []
