"""The ``liveness`` component: the twin never hangs silently (``twin.watchdog`` has the parts).

After each executed step the progress watchdog looks at the hand, the tool and the task events. An
idle operator standing in the robot's way is sent aside at once; a stall climbs the ladder: step aside
in another direction, re-plan without the stalled pairing, then end the run "deadlock" naming who
blocks whom. Its ``quiet_until`` is the watchdog's deadline: the step where a stall would be seen is
an ordinary one, never skipped over.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner import rules
from twin import events as ev
from twin import watchdog as wd
from twin.components.clock import first_step_reaching
from twin.components.state import EndReason


class Liveness:
    def __init__(self, state, human, robot, safety, *, timeout_s: float, planner_id: str, h: float,
                 emit: Callable[[float, ev.Record], None], facing: float = 3.141592653589793):
        self.state, self.human, self.robot, self.safety = state, human, robot, safety
        self.h = h
        self.product = state.product
        self.planner_id = planner_id
        self.emit = emit
        self.watchdog = wd.ProgressWatchdog(timeout_s)
        self.ladder = wd.StallLadder()
        self.aside_for: tuple[str, int] | None = None
        self.aside_attempt = 0
        self.deadlock: dict[str, str] | None = None
        self.facing = facing  # where the operator faces (rad): step-aside points lie on that side
        self._swept: tuple | None = None
        self._checked: tuple | None = None

    def quiet_until(self) -> float | None:
        """The watchdog's deadline (the master keeps the step that sees it an ordinary one), or ``None``
        when a step-aside is due now."""
        if self.aside_target() is not None:
            return None
        return self.watchdog.since + self.watchdog.timeout_s - 1e-6

    def next_step(self, n: int) -> int:
        """``n`` while a step-aside is due; else the step before the one that sees the watchdog's deadline
        (the step where a stall would be seen is an ordinary one, never skipped into)."""
        until = self.quiet_until()
        return n if until is None else first_step_reaching(until, n, self.h) - 1

    def after_step(self, t1: float, hand, tool, sep: float, status) -> None:
        s = self.state
        if self.watchdog.step(t1, hand, tuple(float(x) for x in tool), s.task_event):
            self.on_stall(t1, sep, status)
        elif s.task_event:
            self.ladder.clear()
            s.stall_excluded.clear()
            s.vetoed.clear()
            s.vetoes_since_event.clear()

    def after_skip(self, t1: float, hand, tool) -> None:
        """Nothing moves in a skipped stretch: the watchdog sees its first step (it may re-anchor there,
        as in lock-step); its deadline lies beyond the last (``quiet_until``)."""
        self.watchdog.step(t1, hand, tuple(float(x) for x in tool), False)

    # -- step aside ---------------------------------------------------------------------------
    # Horizontal radius of the robot's base column (m): the shoulder's bounding capsule turning about the base
    # axis; no body point is sent inside it.
    BASE_COLUMN = 0.25

    def clearances(self) -> tuple[float, float]:
        """How far the body (surface to surface) and the hand's point must stay from the robot's swept path for
        it to pass without a stop: the protective distance at the floor speed and twice the tool's speed cap,
        and the larger safety range plus the uncertainty, each with the monitor's resume margin and half its
        slow band."""
        c = self.safety.monitor.config
        cell = self.product.cell
        margins = c.resume_margin + c.slow_band / 2
        body = self.safety.monitor.protective_distance(0.0, 2.0 * cell.ee_speed) + margins
        hand = max(self.safety.sr_cell.sr2 + c.uncertainty, body) + margins
        return body, hand

    def swept_path(self, task_id: str, fresh: bool = False) -> wd.SweptPath:
        """The robot's capsules along what is left of its way to the task and back (cached per task)."""
        if fresh or self._swept is None or self._swept[0] != task_id:
            from twin.cell.proximity import robot_capsules

            robot = self.robot
            qs = robot.executor.remaining_path(robot.cell.joint_positions())
            a, b, r = robot.kin.capsules(qs)
            self._swept = (task_id, wd.SweptPath.from_samples(a, b, r, [c.link for c in robot_capsules()]))
        return self._swept[1]

    def aside_target(self, attempt: int | None = None):
        """``(aside, k, clear, tool)`` for a step-aside the operator should make now, else None (no side effect)."""
        s = self.state
        a = s.active["robot"]
        if a is None or s.active["human"] is not None:
            return None
        if attempt is None and self.aside_for is not None and self.aside_for[0] == a.task.id:
            return None
        human = self.human
        clear, clear_hand = self.clearances()
        radii = self.robot.cell.proximity.radii
        if attempt is None:
            key = (a.task.id, human.body_version)
            if key == self._checked:
                return None  # the body has not moved since it was found clear of this task's path
            self._checked = key
            path = self.swept_path(a.task.id)
            hand = np.asarray(human.hand, dtype=float)[None, :]
            near_hand = float((wd.segment_distances(hand, hand, path.a, path.b) - path.r).min())
            if path.clearance(human.body, radii)[0] >= clear and near_hand >= clear_hand:
                return None
        path = self.swept_path(a.task.id, fresh=attempt is not None)
        k = self.aside_attempt if attempt is None else attempt
        cell = self.product.cell
        pelvis = human.body[0]
        found = wd.body_aside_point(human.hand, (float(pelvis[0]), float(pelvis[1])), self.facing, path, clear * 1.05,
                                    k, human.pose_for, radii, base=cell.robot_base, base_column=self.BASE_COLUMN,
                                    table_top=cell.table_center[2], clear_hand=clear_hand * 1.05)
        if found is None:
            return None
        tool = tuple(float(x) for x in self.robot.tcp())
        return found[0], k, clear, tool

    def clear_the_way(self, t: float, *, attempt: int | None = None) -> bool:
        """An idle operator standing in the robot's way steps aside (FMU command 3).

        The SSM monitor would otherwise hold the robot for as long as the operator
        rests there -- forever, on a product as small as the HDD where every
        stand-by point lies within the safety range of some task. The way is the
        whole path from the tool's *actual* position to its task point; the
        operator goes to a point clear of it by the stop distance in force plus
        the monitor's margins (twin.watchdog.aside_point). ``attempt`` (from the
        watchdog, after a stall) asks for another direction. True when sent.
        """
        target = self.aside_target(attempt)
        if target is None:
            return False
        aside, k, clear, tool = target
        a = self.state.active["robot"]
        self.human.sync(t, self.robot.tcp())  # the FMU reaches t with its old inputs first
        self.human.step_aside(aside)
        self.aside_for = (a.task.id, k)
        self.emit(t, ev.Message(
            f"operator steps aside to ({aside[0]:.3f}, {aside[1]:.3f}) to clear task {a.task.id} for the robot "
            f"(tool at ({tool[0]:.3f}, {tool[1]:.3f}), clearance {clear:.3f} m)"))
        return True

    # -- stalls -------------------------------------------------------------------------------
    def on_stall(self, t: float, sep: float, status) -> None:
        """The watchdog saw no progress: step aside, then re-plan without the stalled pairing, then end."""
        s = self.state
        robot, human = s.active["robot"], s.active["human"]
        can_aside = robot is not None and human is None
        can_replan = bool(s.free_workers()) and bool(s.remaining)
        action = self.ladder.next_action(can_aside, can_replan)
        self.watchdog.reset(t, self.human.hand, tuple(float(x) for x in self.robot.tcp()))
        if action == "aside":
            self.aside_attempt += 1
            if self.clear_the_way(t, attempt=self.aside_attempt):
                return
            action = self.ladder.next_action(False, can_replan)
        if action == "replan":
            excluded = {(v.task, v.worker) for v in s.last_refused if v.task and v.worker}
            s.stall_excluded |= excluded
            s.need_round = True
            without = " without " + ", ".join(f"{a}->{b}" for a, b in sorted(excluded)) if excluded else ""
            self.emit(t, ev.Message(f"no progress for {self.watchdog.timeout_s:.0f} s: re-plan{without}"))
            return
        blocker, blocked, why = self.who_blocks(sep, status)
        parts = ((status.human_part, status.robot_link) if s.active["robot"] is not None and status.stopped
                 else (None, None))
        self.emit(t, ev.Deadlock(blocker, blocked, why, round(t - self.watchdog.timeout_s, 6), *parts))
        self.deadlock = {"blocker": blocker, "blocked": blocked, "reason": why}
        if parts[0] is not None:
            self.deadlock.update(human_part=parts[0], robot_link=parts[1])
        s.stop_reason = EndReason.DEADLOCK

    def who_blocks(self, sep: float, status) -> tuple[str, str, str]:
        s = self.state
        robot, human = s.active["robot"], s.active["human"]
        if robot is not None and status.stopped:
            who = "human" if human is None else f"human (on {human.task.id})"
            return who, f"robot (on {robot.task.id})", (
                f"protective stop: the operator's {status.human_part} is {sep:.3f} m from the robot's "
                f"{status.robot_link}, stop distance {status.stop_distance:.3f} m (hand to robot "
                f"{status.hand_separation:.3f} m)")
        left = sorted(set(s.remaining) - set(rules.blocked_closure(self.product, s.cap.tasks, s.done)))
        if s.vetoes_since_event:
            vetoes = ", ".join(f"{tk}->{w} {k} time{'s' if k > 1 else ''}"
                               for (tk, w), k in sorted(s.vetoes_since_event.items()))
            return "supervisor", ", ".join(s.free_workers()) or "cell", (
                f"every pairing left for tasks {', '.join(left)} was vetoed since the last task ended ({vetoes})")
        refused = "; ".join(f"{v.task}->{v.worker}: {v.kind.value}" for v in s.last_refused)
        return "planner " + self.planner_id, ", ".join(s.free_workers()) or "cell", (
            f"no admissible assignment for tasks {', '.join(left)}" + (f" (refused: {refused})" if refused else ""))
