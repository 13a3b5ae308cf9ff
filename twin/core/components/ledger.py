"""The ``ledger``: the task ledger of a run (twin.core.components.state.RunState) and what moves it.

A decision's assignments are dispatched here (the operator's order with 000's stand-by hint, the robot's
task with its tool action), tasks end here (done: the part leaves the fixture and the planner hears it;
failed: back to the pool, the failure cap counting), violations are booked here (the summary, the event
stream), the predicted stand-by is scored here, and the planner's view of the cell (``CellState``) is made
here. The master calls it; it keeps no state but the ledger and the metrics it writes. What it reads of the
others (hand, tool, the FMU's task count and stand-by, the robot's outcome, the screwdriver's tool action) and
what it tells them (orders, tasks, removed parts, outcomes for the planner) go along the diagram's wires.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from planner.domain import Assignment, CellState, Failure, Product, Task, Worker, WorkerState
from planner.domain import TaskBlocked as PlannerTaskBlocked
from planner.domain import TaskDone as PlannerTaskDone
from planner.domain import TaskFailed as PlannerTaskFailed
from planner.predictor.base import standby_hint
from planner.rules import Violation, ViolationKind
from twin.core import events as ev
from twin.core.components.state import Active, EndReason, RunState, TaskStatus

# Violations counted as unsafe assignments in the summary: a task given to a worker that may never do it.
UNSAFE_ASSIGNMENT_KINDS = frozenset({ViolationKind.HAZARDOUS_TO_HUMAN, ViolationKind.RUSTED_TO_ROBOT,
                                     ViolationKind.ABILITY, ViolationKind.OUT_OF_RANGE})


class TaskLedger:
    def __init__(self, state: RunState, metrics, product: Product, rng, emit: Callable[[float, ev.Record], None]):
        self.state, self.metrics, self.product = state, metrics, product
        self.rng = rng  # the master's stream: screwdriver breakaway torques and removal failures draw from it
        self.emit = emit
        self.u = self.send = None  # wired by the diagram (bind)

    def bind(self, u, send) -> None:
        self.u, self.send = u, send

    # -- what the others read of it ------------------------------------------------------------
    def human_task(self) -> Task | None:
        return self.state.task_of("human")

    def robot_busy(self) -> bool:
        return self.state.active["robot"] is not None

    # -- what the liveness ladder tells it -----------------------------------------------------
    def progress(self) -> None:
        """A task started or ended: the pairings a stall or a veto took out of the rounds are back."""
        s = self.state
        s.stall_excluded.clear()
        s.vetoed.clear()
        s.vetoes_since_event.clear()

    def replan(self, excluded: set[tuple[str, str]]) -> None:
        """A stall: decide again, without ``excluded`` (task, worker) pairings."""
        self.state.stall_excluded |= excluded
        self.state.need_round = True

    def deadlock(self) -> None:
        self.state.stop_reason = EndReason.DEADLOCK

    def vetoed(self, a: Assignment, t: float) -> None:
        """A vetoed task stays in the pool; the planner hears the veto as a failure of that worker."""
        self.state.failures.append(Failure(a.task, a.worker, "vetoed by the supervisor", t))
        self.send.outcome(PlannerTaskFailed(a.task, a.worker, t, "vetoed by the supervisor"))

    def cell_state(self, t: float) -> CellState:
        """What a planner sees at ``t``: tasks, workers, failures, the pairings out of the rounds."""
        s = self.state
        tcp = tuple(float(x) for x in self.u.tcp())
        workers = {}
        for w, pos in (("human", self.u.hand()), ("robot", tcp)):
            a = s.active[w]
            workers[w] = WorkerState(busy=a is not None, position=tuple(pos), task=a.task.id if a else None)
        return CellState(
            t=t, done=frozenset(s.done), remaining=tuple(s.remaining), workers=workers,
            failures=tuple(s.failures), round=s.round, last_human_task=s.last_human_task,
            in_progress=tuple(a.task.id for a in s.active.values() if a is not None),
            blocked=frozenset(s.cap.pairs | s.stall_excluded | set(s.vetoed)),
        )


    def violation(self, v: Violation, separation: float | None = None,
                   pair: tuple[str, str] | None = None) -> None:
        """One typed violation into the summary and the event stream (planner.rules.Violation); a safety
        violation names the pair (human part, robot link)."""
        record = v.to_json()
        if pair is not None:
            record["human_part"], record["robot_link"] = pair
        self.metrics.violations.append(record)
        if v.kind in UNSAFE_ASSIGNMENT_KINDS:
            self.metrics.unsafe_assignments += 1
        self.emit(v.t, ev.SafetyViolation(v.kind.value, v.detail, separation, v.task, v.worker,
                                           *(pair or (None, None))))

    def dispatch(self, a: Assignment, t: float, predicted, predicted_dir) -> None:
        s = self.state
        task = self.product.task(a.task)
        s.remaining.remove(task.id)
        s.active[a.worker] = Active(task, a.worker, t, s.round)
        s.task_event = True
        s.task_state[task.id] = TaskStatus.ACTIVE
        self.emit(t, ev.TaskStarted(task.id, a.worker, s.round))
        if a.worker == "human":
            self.send.order(task, self._hint(task))
            s.pending_standby = {"task": task.id, "round": s.round, "predicted": predicted,
                                 "predicted_direction": predicted_dir}
        else:
            from twin.core.tool_actions import PartRemoval

            action = self.u.tool(task, self.rng) if task.kind == "screw" else PartRemoval(task, self.rng)
            self.send.task(task, action)

    def _hint(self, task: Task) -> tuple[float, float]:
        """000 Sec. III-A Case II: unit vector from the task toward the mean of the unfinished tasks."""
        others = [self.product.task(tid).position[:2] for tid in self.state.remaining if tid != task.id]
        return standby_hint(np.asarray(task.position[:2]), np.asarray(others).reshape(-1, 2))

    def end_task(self, worker: Worker, t: float, outcome: str, detail: dict[str, Any]) -> None:
        s = self.state
        a = s.active[worker]
        if a is None:
            return
        s.active[worker] = None
        s.need_round = True
        s.task_event = True
        tid = a.task.id
        entry = {"task": tid, "worker": worker, "start_s": round(a.start_s, 6), "end_s": round(t, 6),
                 "outcome": "done" if outcome == "done" else "failed"}
        if outcome != "done":
            entry["reason"] = str(detail.get("reason", outcome))
        self.metrics.assignments.append(entry)
        if outcome == "done":
            s.done.add(tid)
            s.task_state[tid] = TaskStatus.DONE
            self.send.removed(tid)  # the screw or part visibly leaves the fixture
            if worker == "human":
                s.last_human_task = tid
            self.emit(t, ev.TaskFinished(tid, worker, a.start_s, detail))
            self.send.outcome(PlannerTaskDone(tid, worker, t))
        else:
            s.task_state[tid] = TaskStatus.FAILED
            s.failures.append(Failure(tid, worker, str(detail.get("reason", outcome)), t))
            reason = str(detail.get("reason", outcome))
            self.emit(t, ev.TaskFailedRecord(tid, worker, a.start_s, reason, detail))
            self.send.outcome(PlannerTaskFailed(tid, worker, t, reason))
            pair_blocked, task_blocked = s.cap.failed(tid, worker)
            if task_blocked:
                s.task_state[tid] = TaskStatus.BLOCKED
            else:
                s.remaining.append(tid)
            if pair_blocked:
                who = None if task_blocked else worker
                self.emit(t, ev.TaskBlockedRecord(tid, who, s.cap.cap, reason))
                self.send.outcome(PlannerTaskBlocked(tid, who, t, s.cap.cap, reason))

    def after_step(self, t1: float) -> None:
        """The step ending at ``t1``: the FMU's count of finished tasks and the robot's outcome end tasks."""
        s = self.state
        u = self.u
        done = u.tasks_done()
        if done > s.tasks_done_seen:
            s.tasks_done_seen = done
            # Drop the command so the next task is a rising edge even at the same target.
            self.send.release()
            self.end_task("human", t1, "done", {})
            # The operator picks the stand-by point the moment the work ends (FMU standby_*); it is
            # what the predictor forecast (000 Sec. III), even if the next order cuts the drift short.
            if s.pending_standby is not None:
                self.standby_reached(t1, u.outputs())
        ended = u.ended()
        if ended is not None:
            outcome, detail = ended
            self.end_task("robot", t1, outcome, detail)

    def standby_reached(self, t: float, hout) -> None:
        s = self.state
        p = s.pending_standby
        s.pending_standby = None
        actual = [hout.standby_x, hout.standby_y, hout.standby_z]
        err = math.dist(actual, p["predicted"]) if p["predicted"] is not None else None
        self.metrics.prediction_error.append({"round": p["round"], "task": p["task"],
                                              "error_m": None if err is None else round(err, 6)})
        self.emit(t, ev.StandbyObserved(p["task"], p["round"], [float(x) for x in actual], p["predicted"],
                                         err, getattr(hout, "standby_direction", None), p["predicted_direction"]))
