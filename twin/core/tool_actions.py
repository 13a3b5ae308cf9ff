"""Tool actions the robot executor runs at a task point.

``ScrewdriverAction`` removes a screw through the CAN screwdriver: it tells
the emulated device which screw the bit sits on (the physical coupling: in a
real cell the bit simply *is* on that screw), starts a loosening job with the
driver and waits for the driver's outcome -- done, or a fault such as the
torque limit on a rusted screw (001 Sec. 3.1.1). The driver is stepped by the
orchestrator's clock, not here.

``PartRemoval`` removes a part: the task's ``robot_time`` elapses, then the
hidden truth of 003 Sec. 4.4 decides (``planner.rules.draw_failure``, the
same draw as the kinematic evaluator's). The draw comes from the
orchestrator's seeded generator.
"""

from __future__ import annotations

import numpy as np

from planner.domain import Task
from planner.rules import draw_failure
from twin.core.cell.task_executor import TaskOutcome

# Loosening speed; the number of turns follows from the task's robot_time so the tool
# phase lasts about that long (001 Table 6: 2 s for the cobot on a normal screw).
SPEED_RPM = 200.0
MIN_TURNS, MAX_TURNS = 0.5, 50.0


class ScrewdriverAction:
    """Unscrew over CAN. A task with a ``chance_of_failure`` (003 Sec. 4.4) is, with that probability,
    a screw seized beyond the tool's torque on this attempt -- the emulator then reports the torque
    limit; otherwise its drawn breakaway torque decides, as for every screw."""

    def __init__(self, driver, emulator, task: Task, rng: np.random.Generator | None = None, *,
                 torque_limit: float = 5.0):
        self.driver = driver
        self.emulator = emulator
        self.torque_limit = torque_limit
        self.turns = float(np.clip(task.robot_time * SPEED_RPM / 60.0, MIN_TURNS, MAX_TURNS))
        self.handle = None
        self.seized = False
        if rng is not None:
            self.seized = draw_failure(task, rng)[0]  # 003 Sec. 4.4, the rule book's draw

    def start(self, task: Task, t: float) -> None:
        if self.emulator is not None:
            self.emulator.engage(task.id, task.condition, seized=self.seized)
        else:
            self.driver.send_engage(task.id, task.condition, t)
        self.handle = self.driver.begin_unscrew(task.id, self.torque_limit, self.turns, t, speed_rpm=SPEED_RPM)

    def quiet_until(self) -> float | None:
        """While the job runs nothing changes here until the driver hears the device's outcome, and the
        driver hears frames only when the master exchanges them, between macro steps: the arm may hold
        its pose unstepped until then (the CAN link itself keeps its own rate)."""
        if self.handle is None or self.handle.outcome is not None:
            return None
        return float("inf")

    def step(self, t: float) -> TaskOutcome | None:
        out = self.handle.outcome if self.handle is not None else None
        if out is None:
            return None
        detail = {"fault": out.fault.name.lower(), "peak_torque_nm": round(out.peak_torque_nm, 4),
                  "turns": round(out.turns, 4), "duration_s": round(out.duration_s, 4), "retries": out.retries}
        if out.ok:
            return TaskOutcome("done", "", detail)
        return TaskOutcome("failed", out.fault.name.lower() if out.fault.name != "NONE" else out.detail, detail)


class PartRemoval:
    def __init__(self, task: Task, rng: np.random.Generator):
        self.rng = rng
        self.end: float | None = None
        self.fail = False
        self.p = 0.0

    def start(self, task: Task, t: float) -> None:
        self.end = t + task.robot_time
        self.fail, self.p = draw_failure(task, self.rng)  # 003 Sec. 4.4, the rule book's draw

    def quiet_until(self) -> float | None:
        """Nothing happens before the removal time is up (the executor may hold the arm without stepping)."""
        return None if self.end is None else self.end - 1e-9

    def step(self, t: float) -> TaskOutcome | None:
        if self.end is None or t < self.end - 1e-9:
            return None
        detail = {"chance_of_failure": round(self.p, 4)}
        return TaskOutcome("failed", "removal_failed", detail) if self.fail else TaskOutcome("done", "", detail)
