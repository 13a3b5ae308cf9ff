"""Robot tasks in MuJoCo: a whole toybox pass, outcomes, tracking, contacts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.domain import Task
from twin.core.cell.kinematics import Kinematics
from twin.core.cell.scene import Cell
from twin.core.cell.task_executor import ExecutorStatus, RobotTaskExecutor, TaskOutcome, TimedToolAction, ToolAction
from twin.core.scenario import load

# Stated bounds: MuJoCo's tip within 1 mm of the commanded tip, joints within 1 mrad.
TCP_TRACKING_BOUND = 1e-3
JOINT_TRACKING_BOUND = 1e-3


@pytest.fixture(scope="module")
def toybox():
    return load("toybox").product


def _setup(product, **kw):
    cell = Cell(product)
    kin = Kinematics(product.cell.robot_base)
    return cell, kin, RobotTaskExecutor(cell, kin, **kw)


def _run_task(cell, kin, ex, task, tool, override=lambda t: 1.0, log=None):
    """Step executor and physics on one clock until the task ends; return the report."""
    status = ex.start(task, tool)
    phases, contacts, worst_tcp, worst_q, tool_tcp = [], set(), 0.0, 0.0, 0.0
    tool_steps = 0
    while status.busy:
        t = cell.time
        status = ex.step(t, override(t))
        cell.step(1)
        if not phases or phases[-1] != status.phase:
            phases.append(status.phase)
        for c in cell.contacts():
            contacts.add((c.geom1, c.geom2))
        ref = ex.motion.last.q
        worst_q = max(worst_q, float(np.max(np.abs(cell.joint_positions() - ref))))
        worst_tcp = max(worst_tcp, float(np.linalg.norm(cell.tcp_position() - kin.tcp_position(ref))))
        if status.phase == "tool":
            tool_steps += 1
            tool_tcp = max(tool_tcp, float(np.linalg.norm(cell.tcp_position() - np.array(task.position))))
        if log is not None:
            log.append(cell.joint_positions())
    return dict(status=status, phases=phases, contacts=contacts, tcp=worst_tcp, q=worst_q,
                tool_tcp=tool_tcp, tool_steps=tool_steps)


def test_whole_toybox_pass_without_contacts(toybox):
    cell, kin, ex = _setup(toybox)
    for i, task in enumerate(toybox.tasks):
        # The first screw takes its full robot_time; the rest 1 s, to keep the test short.
        tool = TimedToolAction() if i == 0 else TimedToolAction(1.0)
        rep = _run_task(cell, kin, ex, task, tool)
        assert rep["status"].outcome == TaskOutcome("done"), task.id
        assert rep["phases"] == ["approach", "descend", "tool", "retract", "done"]
        assert rep["contacts"] == set(), (task.id, rep["contacts"])
        assert rep["tcp"] < TCP_TRACKING_BOUND and rep["q"] < JOINT_TRACKING_BOUND
        # Held at the task point for the task's robot_time.
        assert rep["tool_tcp"] < 5e-4
        expected = task.robot_time if i == 0 else 1.0
        assert rep["tool_steps"] * cell.timestep == pytest.approx(expected, abs=2 * cell.timestep)
        assert cell.is_removed(task.id)
        assert cell.tcp_position()[2] >= task.position[2] + ex.approach_height - 1e-3


def test_whole_hdd_pass_without_contacts():
    """Parts and screws packed closely (spindle screws 12 mm from the spindle)."""
    product = load("hdd").product
    cell, kin, ex = _setup(product)
    for task in product.tasks:  # file order respects the precedence
        rep = _run_task(cell, kin, ex, task, TimedToolAction(0.2))
        assert rep["status"].outcome == TaskOutcome("done"), task.id
        assert rep["contacts"] == set(), (task.id, rep["contacts"])
        assert rep["tcp"] < TCP_TRACKING_BOUND and rep["tool_tcp"] < 5e-4
    assert all(cell.is_removed(t.id) for t in product.tasks)


class FailingTool:
    def __init__(self, after: float):
        self.after = after
        self.t0 = 0.0

    def start(self, task: Task, t: float) -> None:
        self.t0 = t

    def step(self, t: float) -> TaskOutcome | None:
        return TaskOutcome("failed", "screw head stripped") if t - self.t0 >= self.after else None


def test_failed_tool_action_retracts_and_leaves_the_screw(toybox):
    cell, kin, ex = _setup(toybox)
    assert isinstance(FailingTool(0.5), ToolAction)
    rep = _run_task(cell, kin, ex, toybox.task("2"), FailingTool(0.5))
    assert rep["status"] == ExecutorStatus("failed", "2", TaskOutcome("failed", "screw head stripped"))
    assert rep["phases"][-2:] == ["retract", "failed"]
    assert not cell.is_removed("2")
    assert rep["contacts"] == set()


def test_unreachable_task_is_reported_before_anything_moves(toybox):
    cell, kin, ex = _setup(toybox)
    far = dataclasses.replace(toybox.task("1"), position=(1.5, 0.4, 0.1))
    q0 = cell.joint_positions()
    status = ex.start(far, TimedToolAction())
    assert status.phase == "unreachable" and not status.busy
    assert status.outcome.status == "unreachable" and "approach" in status.outcome.reason
    for _ in range(50):
        ex.step(cell.time)
        cell.step(1)
    assert np.max(np.abs(cell.joint_positions() - q0)) < 1e-9
    # The executor takes the next task normally.
    rep = _run_task(cell, kin, ex, toybox.task("1"), TimedToolAction(0.2))
    assert rep["status"].outcome == TaskOutcome("done")


def test_busy_executor_refuses_a_second_task(toybox):
    cell, kin, ex = _setup(toybox)
    ex.start(toybox.task("1"), TimedToolAction())
    with pytest.raises(RuntimeError):
        ex.start(toybox.task("2"), TimedToolAction())


def test_random_moves_track_in_mujoco_without_contacts(toybox):
    cell, kin, ex = _setup(toybox)
    rng = np.random.default_rng(21)
    q = kin.home.copy()
    for _ in range(6):
        target = [rng.uniform(0.25, 0.65), rng.uniform(-0.35, 0.35), rng.uniform(0.18, 0.4)]
        r = kin.solve_down(target, q, seed=0)
        assert r.ok
        status = ex.start_move(r.q)
        worst_tcp = worst_q = 0.0
        while status.busy:
            status = ex.step(cell.time)
            cell.step(1)
            ref = ex.motion.last.q
            worst_q = max(worst_q, float(np.max(np.abs(cell.joint_positions() - ref))))
            worst_tcp = max(worst_tcp, float(np.linalg.norm(cell.tcp_position() - kin.tcp_position(ref))))
            assert cell.contacts() == []
        assert status.outcome == TaskOutcome("done")
        assert worst_tcp < TCP_TRACKING_BOUND and worst_q < JOINT_TRACKING_BOUND
        q = r.q


def test_safety_stop_mid_task_then_resume(toybox):
    cell, kin, ex = _setup(toybox)
    task = toybox.task("5")
    log: list[np.ndarray] = []
    rep = _run_task(cell, kin, ex, task, TimedToolAction(0.5), override=lambda t: 0.0 if 1.0 <= t < 3.0 else 1.0, log=log)
    assert rep["status"].outcome == TaskOutcome("done")
    assert rep["contacts"] == set() and rep["tcp"] < TCP_TRACKING_BOUND
    q = np.array(log)
    # Standing still for most of the stop (after the jerk-limited braking).
    still = q[int(2.0 / cell.timestep) : int(2.9 / cell.timestep)]
    assert np.max(np.ptp(still, axis=0)) < 1e-6


def test_same_inputs_same_motion(toybox):
    runs = []
    for _ in range(2):
        cell, kin, ex = _setup(toybox, seed=4)
        for tid in ("1", "4"):
            _run_task(cell, kin, ex, toybox.task(tid), TimedToolAction(0.1))
        runs.append(cell.get_state())
    assert np.array_equal(runs[0], runs[1])
