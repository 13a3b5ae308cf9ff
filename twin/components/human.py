"""The ``human`` component: the operator's motion model (the FMU, or an injected stand-in with its ports).

Its outputs are the FMU's -- the working hand, its phase and counters -- and the whole body: twelve points
with their velocities (``body()``, ``twin.body.BODY_POINTS``), read after every step the FMU takes.

It is stepped at the macro step while the hand moves. A resting hand (working or standing by) whose
inputs did not change is not stepped at all: the next step takes the FMU in one ``doStep`` from where
its clock stands up to the current time (the FMU is exact whatever the step size, fmus/README.md),
never past ``next_event_s``, the end of its current phase.
"""

from __future__ import annotations

from typing import Any

from planner.domain import Task
from twin.components.clock import clock, first_step_reaching
from twin.human_fmu import Command, Phase

# Long enough for any step-aside on a table to end (s): the probe of pose_for plays it to its end.
PROBE_S = 120.0


class HumanComponent:
    def __init__(self, fmu: Any, h: float, lockstep: bool):
        self.fmu = fmu
        self.h = h
        self.lockstep = lockstep
        self.t = 0.0  # where the FMU's clock stands (behind the master while the hand rests unstepped)
        self.inputs_seen = -1  # FMU inputs changed since its last step: it must be stepped
        # Read at the first step (start): an injected human is checked for its ports by the diagram first.
        self.out = None
        self.hand = None
        self.body = None  # (12, 6): the body points and their velocities (twin.body.BODY_POINTS)
        self.body_version = 0  # bumped whenever the body is read anew
        self.do_steps = 0  # FMU doStep calls (twin bench's work counts)

    def start(self) -> None:
        """At the first macro step: the outputs as the FMU gives them after initialisation."""
        self.out = self.fmu.outputs()
        self.hand = (self.out.hand_x, self.out.hand_y, self.out.hand_z)
        self.body = self.fmu.body()
        self.body_version += 1
        self.t = 0.0
        self.inputs_seen = -1

    # -- when it needs a step ---------------------------------------------------------------
    def quiet(self) -> bool:
        """The hand rests (working or standing by) and no input changed since the FMU's last step."""
        out = self.out
        return out.hand_speed_now == 0.0 and out.state in (Phase.IDLE, Phase.WORKING) and self.fmu.input_version == self.inputs_seen

    def quiet_until(self) -> float | None:
        """The end of the resting phase (``next_event_s``), or ``None`` while the hand moves."""
        return self.out.next_event_s if self.quiet() else None

    def next_step(self, n: int) -> int:
        """The first macro step from ``n`` on that this component needs (``n``: this one)."""
        until = self.quiet_until()
        return n if until is None else first_step_reaching(until, n, self.h)

    # -- stepping -----------------------------------------------------------------------------
    def sync(self, t: float, tool) -> None:
        """Bring the FMU to ``t`` with the inputs it has (one long step over a resting hand)."""
        if self.t < t:
            self.fmu.set_inputs(robot_x=float(tool[0]), robot_y=float(tool[1]), robot_z=float(tool[2]))
            self.fmu.do_step(self.t, t - self.t)
            self.do_steps += 1
            self.t = t

    def step(self, n: int, tool):
        """The FMU over step ``n``, seeing the tool where it is at ``t_n``; a resting hand whose phase
        does not end in this step is not stepped."""
        if not self.lockstep and self.quiet() and n < first_step_reaching(self.out.next_event_s, n, self.h):
            return self.out
        t = clock(n, self.h)
        self.sync(t, tool)
        fmu = self.fmu
        fmu.set_inputs(robot_x=float(tool[0]), robot_y=float(tool[1]), robot_z=float(tool[2]))
        fmu.do_step(t, self.h)
        self.do_steps += 1
        self.t = clock(n + 1, self.h)
        self.inputs_seen = fmu.input_version
        self.out = fmu.outputs()
        self.hand = (self.out.hand_x, self.out.hand_y, self.out.hand_z)
        self.body = fmu.body()
        self.body_version += 1
        return self.out

    # -- orders from the master -----------------------------------------------------------------
    def order(self, task: Task, hint: tuple[float, float]) -> None:
        """Start ``task`` (Command.WORK); ``hint`` is 000 Case II's direction of the unfinished tasks."""
        p = task.position
        self.fmu.set_inputs(target_x=p[0], target_y=p[1], target_z=p[2], work_time=task.human_time,
                            condition=1 if task.rusted else 0, hint_x=hint[0], hint_y=hint[1], command=Command.WORK)

    def step_aside(self, point) -> None:
        """Go to ``point`` and rest there (Command.STEP_ASIDE: no work, not counted)."""
        self.fmu.set_inputs(target_x=point[0], target_y=point[1], target_z=point[2], command=Command.STEP_ASIDE)

    def pose_for(self, point) -> tuple | None:
        """How the operator would stand with the working hand stepped aside to ``point``: ``(body points (12, 6),
        reachable)``, from the FMU itself (its state saved, the step-aside played to its end, the state restored:
        the run does not notice), or None for a human that cannot be asked (no FMU state)."""
        fmu = self.fmu
        if not all(callable(getattr(fmu, m, None)) for m in ("get_state", "set_state", "posture", "release_state")):
            return None
        version = fmu.input_version
        snap = fmu.get_state()
        try:
            fmu.set_inputs(target_x=float(point[0]), target_y=float(point[1]), target_z=float(point[2]), command=Command.STEP_ASIDE)
            fmu.do_step(self.t, PROBE_S)
            return fmu.body(), bool(fmu.posture().reachable)
        finally:
            fmu.set_state(snap)
            fmu.release_state(snap)
            fmu.input_version = version

    def release(self) -> None:
        """Drop the command, so the next order is a rising edge even at the same target."""
        self.fmu.set_inputs(command=Command.STAND_BY)

    def outputs_dict(self, out=None) -> dict[str, float]:
        return self.fmu.outputs_dict(self.out if out is None else out)

    def terminate(self) -> None:
        if hasattr(self.fmu, "terminate"):
            self.fmu.terminate()
