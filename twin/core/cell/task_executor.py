"""One robot task as a state machine: approach -> descend -> tool action -> retract.

The executor is stepped once per control cycle by the twin's clock
(``step(t)`` with ``t = n * h``); it reads no wall clock and starts no thread.
Each cycle it advances the ``JointMotion`` under the safety override and
writes the reference into the MuJoCo ``Cell``; the orchestrator steps the
physics.

* ``approach``: joint move from where the arm is to the approach pose, the
  tool straight down ``approach_height`` above the task point, and at least
  ``clearance_z`` high (so transits pass above every task of the product);
* ``descend``: straight down to the task point (tool tip on the screw head),
  along IK samples of the vertical line (``Kinematics.line``);
* ``tool``: the ``ToolAction`` runs while the TCP is held at the task point;
* ``retract``: straight back up the same line to the approach pose.

The outcome is ``done``, ``failed`` (with the tool's reason) or
``unreachable`` (IK found no pose in the working envelope; reported at
``start`` before anything moves). On ``done`` the screw or part leaves the
fixture (``Cell.remove_task``); on ``failed`` it stays.

The speed override slows and stops the arm only; the tool action runs on the
clock it is given (a screwdriver that must pause in a protective stop is told
so by whoever owns the safety status).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from planner.domain import Task
from twin.core.cell.kinematics import Kinematics
from twin.core.cell.motion import JointMotion, OverrideLimits
from twin.core.cell.scene import Cell

Phase = Literal["idle", "approach", "descend", "tool", "retract", "move", "done", "failed", "unreachable"]
MOTION_PHASES = ("approach", "descend", "retract", "move")
FINAL_PHASES = ("idle", "done", "failed", "unreachable")


@dataclass(frozen=True, slots=True)
class TaskOutcome:
    """How a robot task (or its tool action) ended."""

    status: Literal["done", "failed", "unreachable"]
    reason: str = ""
    # Tool-specific facts for the log (e.g. final torque, CAN status), if any.
    detail: Mapping[str, Any] = field(default_factory=dict, compare=False)


@runtime_checkable
class ToolAction(Protocol):
    """What the tool does at the task point (the CAN screwdriver plugs in here)."""

    def start(self, task: Task, t: float) -> None:
        """Begin working on ``task`` at simulated time ``t``."""

    def step(self, t: float) -> TaskOutcome | None:
        """One control cycle; ``None`` while working, else the outcome."""

    # Optional: ``quiet_until() -> float | None``, the simulated time before which ``step`` returns ``None``
    # and changes nothing (a timed action knows it; one that talks to a device returns ``None``).


class TimedToolAction:
    """The task's ``robot_time`` elapses, then the outcome is ``done``.

    Args:
        duration: overrides ``task.robot_time`` (seconds) when given.
    """

    def __init__(self, duration: float | None = None):
        self.duration = duration
        self._end: float | None = None

    def start(self, task: Task, t: float) -> None:
        self._end = t + (task.robot_time if self.duration is None else self.duration)

    def quiet_until(self) -> float | None:
        return None if self._end is None else self._end - 5e-7

    def step(self, t: float) -> TaskOutcome | None:
        if self._end is None:
            return TaskOutcome("failed", "tool action stepped before start")
        # Half a microsecond of slack: t comes from an integer grid, the end from a sum.
        return TaskOutcome("done") if t >= self._end - 5e-7 else None


@dataclass(frozen=True, slots=True)
class ExecutorStatus:
    """What ``step`` reports, for the orchestrator and the logs."""

    phase: Phase
    task: str | None
    outcome: TaskOutcome | None = None

    @property
    def busy(self) -> bool:
        return self.phase not in FINAL_PHASES


class RobotTaskExecutor:
    """Runs one robot task at a time on the cell.

    Args:
        cell: the MuJoCo cell the references go to.
        kin: Pinocchio kinematics (same URDF, same tool tip).
        approach_height: approach pose height above the task point, metres.
        clearance_z: lowest approach height (world z); default the highest task
            point of the product plus 0.05 m.
        ee_speed: TCP speed cap in m/s; default the product's ``CellSpec.ee_speed``.
        seed: seed of the IK's random starts.
        override_limits: how fast the speed override may change.
    """

    def __init__(
        self,
        cell: Cell,
        kin: Kinematics,
        *,
        approach_height: float = 0.10,
        clearance_z: float | None = None,
        ee_speed: float | None = None,
        seed: int = 0,
        override_limits: OverrideLimits = OverrideLimits(),
    ):
        self.cell = cell
        self.kin = kin
        self.approach_height = approach_height
        tops = [t.position[2] for t in cell.product.tasks]
        self.clearance_z = (max(tops) + 0.05 if tops else 0.0) if clearance_z is None else clearance_z
        speed = cell.product.cell.ee_speed if ee_speed is None else ee_speed
        self.motion = JointMotion(
            kin, cell.joint_targets(), ee_speed=speed, dt=cell.timestep, override_limits=override_limits
        )
        self.seed = seed
        self._phase: Phase = "idle"
        self._task: Task | None = None
        self._tool: ToolAction | None = None
        self._q_approach: np.ndarray | None = None
        self._line: np.ndarray | None = None
        self._outcome: TaskOutcome | None = None
        self._tool_outcome: TaskOutcome | None = None

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def task(self) -> Task | None:
        return self._task

    @property
    def status(self) -> ExecutorStatus:
        return ExecutorStatus(self._phase, self._task.id if self._task else None, self._outcome)

    def approach_point(self, task: Task) -> np.ndarray:
        p = np.asarray(task.position, dtype=float)
        return np.array([p[0], p[1], max(p[2] + self.approach_height, self.clearance_z)])

    def start(self, task: Task, tool_action: ToolAction) -> ExecutorStatus:
        """Plan and begin ``task``; ``unreachable`` comes back at once, nothing moves."""
        if self.status.busy:
            raise RuntimeError(f"robot busy with task {self._task.id if self._task else '?'} ({self._phase})")
        self._task, self._tool, self._outcome, self._tool_outcome = task, tool_action, None, None
        q_now = self.motion.last.q
        app = self.kin.solve_down(self.approach_point(task), q_now, seed=self.seed)
        if not app.ok:
            return self._finish("unreachable", TaskOutcome("unreachable", f"approach pose: IK {app.status}"))
        status, line = self.kin.line(app.q, np.asarray(task.position, dtype=float))
        if status != "ok":
            return self._finish("unreachable", TaskOutcome("unreachable", f"descent to the task point: IK {status}"))
        self._q_approach, self._line = app.q, line
        return self._begin_motion("approach", app.q)

    def remaining_path(self, q_now: np.ndarray, samples: int = 8) -> np.ndarray:
        """The joint configurations the arm still passes through for its task, (K, 6): from ``q_now`` to the
        approach pose (``samples`` steps), then down the straight line to the task point and back."""
        q_now = np.asarray(q_now, dtype=float)
        if self._task is None or self._phase in FINAL_PHASES or self._line is None:
            return q_now[None, :]
        line = np.asarray(self._line)
        if self._phase == "approach" and self._q_approach is not None:
            s = np.linspace(0.0, 1.0, samples)[:, None]
            return np.vstack([q_now + s * (self._q_approach - q_now), line])
        return np.vstack([q_now[None, :], line])

    def start_move(self, q_goal: np.ndarray) -> ExecutorStatus:
        """A plain joint move (e.g. back to home); outcome ``done`` on arrival."""
        if self.status.busy:
            raise RuntimeError(f"robot busy ({self._phase})")
        self._task, self._tool, self._outcome = None, None, None
        return self._begin_motion("move", np.asarray(q_goal, dtype=float))

    def _begin_motion(self, phase: Phase, goal: np.ndarray) -> ExecutorStatus:
        """A joint move to ``goal`` (6,), or a straight TCP line through ``goal`` (K, 6)."""
        plan = self.motion.plan_path(goal) if goal.ndim == 2 else self.motion.plan(goal)
        if not plan.ok:
            return self._finish("failed", TaskOutcome("failed", f"{phase}: {plan.message}"))
        self._phase = phase
        return self.status

    def _finish(self, phase: Phase, outcome: TaskOutcome) -> ExecutorStatus:
        self._phase, self._outcome = phase, outcome
        self.cell.active_task = None
        return self.status

    def quiescent_until(self, override: float = 1.0) -> float | None:
        """Simulated time before which ``step`` would change nothing: ``inf`` when no task runs, the tool
        action's end while the arm holds the task point under a steady ``override``; ``None`` when the
        next control cycle matters (the arm moves, is being slowed, is still settling after a move, or
        the tool talks to a device)."""
        if self._phase not in FINAL_PHASES and (self._phase != "tool" or self._tool is None
                                                or not self.motion.holding(override)):
            return None
        if not self.cell.at_rest():
            return None  # the servo is still settling: a frozen arm would resume with its velocity
        if self._phase in FINAL_PHASES:
            return float("inf")
        fn = getattr(self._tool, "quiet_until", None)
        return fn() if fn is not None else None

    def play(self, k: int, override: float = 1.0) -> bool:
        """``k`` control cycles and physics steps in one go, when they only play the current move (no
        phase ends in them and the override is steady, ``JointMotion.play``); the same references and
        physics as ``k`` calls of :meth:`step` each followed by one physics step. False: nothing done."""
        if self._phase not in MOTION_PHASES:
            return False
        ref = self.motion.play(k, override)
        if ref is None:
            return False
        self.cell.play(*ref)
        return True

    def step(self, t: float, override: float = 1.0) -> ExecutorStatus:
        """One control cycle at simulated time ``t`` under the safety ``override``."""
        sample = self.motion.update(override)
        self.cell.set_joint_targets(sample.q, sample.qd, sample.qdd)
        if self._phase in MOTION_PHASES and sample.finished:
            if self._phase == "approach":
                self.cell.active_task = self._task.id if self._task else None
                return self._begin_motion("descend", self._line)
            if self._phase == "descend":
                assert self._tool is not None and self._task is not None
                self._phase = "tool"
                self._tool.start(self._task, t)
                return self.status
            if self._phase == "retract":
                outcome = self._tool_outcome or TaskOutcome("failed", "no tool outcome")
                return self._finish(outcome.status, outcome)
            return self._finish("done", TaskOutcome("done"))
        if self._phase == "tool":
            assert self._tool is not None and self._task is not None
            result = self._tool.step(t)
            if result is not None:
                self._tool_outcome = result
                if result.status == "done":
                    self.cell.remove_task(self._task.id)
                return self._begin_motion("retract", self._line[::-1])
        return self.status
