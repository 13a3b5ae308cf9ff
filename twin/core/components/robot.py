"""The ``robot`` component: the MuJoCo cell, the task executor and the arm's jerk-limited motion.

While the arm moves, or is being slowed, the physics runs at its 2 ms step: a macro step that only
plays the current move is one batch (``RobotTaskExecutor.play``), one that ends a phase goes cycle by
cycle. An arm that holds its pose at rest -- no task, or a tool action that changes nothing until its
end -- is quiescent: its physics state is kept exactly as it is, no substeps, until the step in which
the tool action ends.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.domain import Task
from twin.core.components.clock import clock, first_step_reaching
from twin.core.context import run_state


@run_state("result", "ended", "tcp_sample")
class RobotComponent:
    def __init__(self, cell, kin, *, seed: int, h: float, lockstep: bool):
        from twin.core.cell.task_executor import RobotTaskExecutor

        self.cell = cell
        self.kin = kin
        self.h = h
        self.lockstep = lockstep
        self.executor = RobotTaskExecutor(cell, kin, seed=seed)
        self.motion = self.executor.motion
        self.result = None  # an outcome known at start (unreachable): reported at the next step
        self.ended: tuple[str, dict[str, Any]] | None = None  # (outcome, detail) of a task that ended in the last step
        # The tool position sampled where the master books a step (after the physics, or at a skipped stretch's
        # start), held through the step's bookkeeping: a part removed meanwhile re-runs the scene's kinematics
        # (Cell.remove_task), which must not move the tool the step's records and watchdog see.
        self.tcp_sample: np.ndarray | None = None
        self.dt = cell.timestep
        self.substeps = int(round(h / self.dt))
        self.u = None  # the inputs, wired by the diagram (bind): the speed override, the hand and its range

    def bind(self, u, send) -> None:  # noqa: ARG002 - the robot sends no events
        self.u = u

    @property
    def phase(self) -> str:
        return self.executor.phase

    def tcp(self) -> np.ndarray:
        return self.cell.tcp_position()

    def tcp_speed(self) -> float:
        """The commanded tool speed while a task runs, else 0 (the recorder logs it; the safety monitor reads the
        robot's speed at the closest point from MuJoCo's link velocity)."""
        return float(self.motion.tcp_speed()) if self.executor.status.busy else 0.0

    def quiet_until(self, override: float | None = None) -> float | None:
        """Until when the arm holds at rest and its tool action changes nothing (``None``: it needs the next
        step). ``override`` defaults to the one on the wire from the safety monitor."""
        if self.result is not None:
            return None
        return self.executor.quiescent_until(self.u.speed_override() if override is None else override)

    def next_step(self, n: int) -> int:
        until = self.quiet_until()
        return n if until is None else first_step_reaching(until, n, self.h)

    def sample(self) -> np.ndarray:
        """Sample the tool position (``tcp_sample``) and return it."""
        self.tcp_sample = self.cell.tcp_position()
        return self.tcp_sample

    def show_hand(self) -> None:
        """The hand marker and its safety-range sphere in the scene, where the inputs say."""
        self.cell.set_hand(np.asarray(self.u.hand()), self.u.safety_range())

    def path_left(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arm's capsules (ends ``a``, ``b``, radii) along what is left of its way to the task and back."""
        return self.kin.capsules(self.executor.remaining_path(self.cell.joint_positions()))

    def start(self, task: Task, action: Any) -> None:
        status = self.executor.start(task, action)
        if not status.busy:  # unreachable: reported at once, nothing moved
            self.result = status.outcome

    def advance(self, n: int, active: bool) -> None:
        """The MuJoCo substeps of macro step ``n`` under the speed override on the wire; ``ended`` is (outcome,
        detail) when the robot task (``active``: the ledger has one) ended in it.

        Lock-step runs the physics every step; otherwise a quiescent arm is not stepped."""
        self.ended = self._advance(n, self.u.speed_override(), active)

    def _advance(self, n: int, override: float, active: bool) -> tuple[str, dict[str, Any]] | None:
        result = self.result
        self.result = None
        cell, ex = self.cell, self.executor
        sub = self.substeps
        was_busy = ex.status.busy
        if not self.lockstep and result is None:
            until = self.quiet_until(override)
            if until is not None and n < first_step_reaching(until, n, self.h):
                return None
        if not was_busy:
            # The arm holds its last reference: nothing for the controller to do, physics only.
            cell.step(sub)
            sub = 0
        elif result is None and ex.play(sub, override):
            sub = 0  # the whole macro step only played the current move: no phase ended in it
        for k in range(sub):
            status = ex.step(clock(n * sub + k + 1, self.dt), override)
            cell.step(1)
            if was_busy and not status.busy and result is None:
                result = status.outcome
                was_busy = False
        if result is None or not active:
            return None
        detail = dict(result.detail)
        if result.reason:
            detail["reason"] = result.reason
        return result.status, detail
