"""The ``liveness`` component: the twin never hangs silently (``twin.watchdog`` has the parts).

After each executed step the progress watchdog looks at the hand, the tool and the task events. An
idle operator standing in the robot's way is sent aside at once; a stall climbs the ladder: step aside
in another direction, re-plan without the stalled pairing, then end the run "deadlock" naming who
blocks whom. Its ``quiet_until`` is the watchdog's deadline: the step where a stall would be seen is
an ordinary one, never skipped over.
"""

from __future__ import annotations

from collections.abc import Callable

from planner import rules
from twin import events as ev
from twin import watchdog as wd
from twin.components.clock import first_step_reaching


class Liveness:
    def __init__(self, state, human, robot, safety, *, timeout_s: float, planner_id: str, h: float,
                 emit: Callable[[float, ev.Record], None]):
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
    def aside_target(self, attempt: int | None = None):
        """``(aside, k, clear, tool)`` for a step-aside the operator should make now, else None (no side effect)."""
        s = self.state
        a = s.active["robot"]
        if a is None or s.active["human"] is not None:
            return None
        if attempt is None and self.aside_for is not None and self.aside_for[0] == a.task.id:
            return None
        p = a.task.position
        tool = tuple(float(x) for x in self.robot.tcp())
        c = self.safety.monitor.config
        clear = (max(self.product.cell.sr2 + c.uncertainty, self.safety.last_stop_distance) + c.resume_margin
                 + c.slow_band / 2)
        hand = self.human.hand
        if attempt is None and wd.distance_to_segment(hand, tool, p) >= clear:
            return None
        k = self.aside_attempt if attempt is None else attempt
        aside = wd.aside_point(hand, tool, p, clear * 1.05, k, fallback=self.product.cell.human_start)
        if aside is None:
            return None
        return aside, k, clear, tool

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
        self.emit(t, ev.Deadlock(blocker, blocked, why, round(t - self.watchdog.timeout_s, 6)))
        self.deadlock = {"blocker": blocker, "blocked": blocked, "reason": why}
        s.stop_reason = "deadlock"

    def who_blocks(self, sep: float, status) -> tuple[str, str, str]:
        s = self.state
        robot, human = s.active["robot"], s.active["human"]
        if robot is not None and status.stopped:
            who = "human" if human is None else f"human (on {human.task.id})"
            return who, f"robot (on {robot.task.id})", (
                f"protective stop: the hand is {sep:.3f} m from the tool, stop distance {status.stop_distance:.3f} m")
        left = sorted(set(s.remaining) - set(rules.blocked_closure(self.product, s.cap.tasks, s.done)))
        if s.vetoes_since_event:
            vetoes = ", ".join(f"{tk}->{w} {k} time{'s' if k > 1 else ''}"
                               for (tk, w), k in sorted(s.vetoes_since_event.items()))
            return "supervisor", ", ".join(s.free_workers()) or "cell", (
                f"every pairing left for tasks {', '.join(left)} was vetoed since the last task ended ({vetoes})")
        refused = "; ".join(f"{v.task}->{v.worker}: {v.kind.value}" for v in s.last_refused)
        return "planner " + self.planner_id, ", ".join(s.free_workers()) or "cell", (
            f"no admissible assignment for tasks {', '.join(left)}" + (f" (refused: {refused})" if refused else ""))
