"""The ``safety`` component: speed and separation monitoring with the safety range in force.

Which range applies is the rule book's (``planner.rules.safety_range``: SR2 while the human works on
or heads to a rusted screw), over the ranges in ``sr_cell`` that a supervisor may change live. It is
evaluated whenever either position can change; the steps the master skips are counted, not evaluated.
"""

from __future__ import annotations

from planner import rules
from planner.domain import Task
from twin.safety import SafetyMonitor, SafetyStatus, SSMConfig


class SafetyComponent:
    def __init__(self, config: SSMConfig | None, sr_cell):
        self.monitor = SafetyMonitor(config)
        self.sr_cell = sr_cell
        self.sr_now = sr_cell.sr1
        self.override = 1.0  # for the robot's next step: one step old, within the reaction time T_r
        self.status: SafetyStatus | None = None
        self.last_stop_distance = 0.0

    def safety_range(self, human_task: Task | None) -> float:
        """The human's safety range in force (001 Eq. 1, as the rule book states it)."""
        return rules.safety_range(self.sr_cell, human_task)

    def check(self, sep: float, v_h: float, v_r: float, human_task: Task | None, robot_active: bool) -> SafetyStatus:
        self.sr_now = sr = self.safety_range(human_task)
        status = self.monitor.check(sep, v_h, v_r, sr, robot_active=robot_active)
        self.override = status.override
        self.status = status
        self.last_stop_distance = status.stop_distance
        return status

    def count_stopped(self, k: int) -> None:
        """``k`` more steps of a stop that holds (skipped steps are counted, not evaluated)."""
        self.monitor.time_in_stop_steps += k
