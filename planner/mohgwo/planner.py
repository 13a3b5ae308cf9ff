"""``mohgwo-v1``: optimise a Pareto front on ``reset``, follow one plan of it, re-optimise after a failure."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from planner import rules
from planner.base import PlannerBase
from planner.config_keys import MOHGWO_KEYS, Key
from planner.domain import (
    Assignment,
    CellState,
    Decision,
    Event,
    Product,
    TaskBlocked,
    TaskDone,
    TaskFailed,
    Worker,
)
from planner.mohgwo.front import Front, solve
from planner.mohgwo.model import ModelError, check_ratings
from planner.mohgwo.pick import RULES, pick


class PlanFollower(PlannerBase):
    """Dispatch a fixed plan -- an ordered list of (task, worker) -- in the round loop.

    Each free worker gets *its* next task of the plan when that task's AND/OR
    predecessors are done and, in a parallel cell, it lies outside the human's
    safety range (001 Eq. 1) of where the other worker is working; otherwise
    the worker waits (it never skips ahead in its own list). In a sequential
    cell only the next task of the whole plan is dispatched. After a
    ``TaskFailed`` the remaining tasks are re-optimised with MOHGWO (the
    failing worker is kept off that task when the other may do it) and the
    new plan is chosen by ``config["prefer"]`` or the balanced rule.

    Tasks the plan leaves out are the AND/OR alternatives it excludes; the
    round loop can ask for them with :meth:`excluded_tasks`, and once only
    those are left :meth:`decide` returns an empty decision whose ``note``
    starts with ``"complete"``.
    """

    def __init__(self) -> None:
        super().__init__()
        self.plan: list[tuple[str, Worker]] = []
        self._plan_ids: set[str] = set()
        self._done: set[str] = set()
        self._banned: set[tuple[str, Worker]] = set()
        self._replan = False
        self.replans = 0
        self.front: Front | None = None
        self.chosen: int | None = None
        self.pick_rule: str = ""

    # -- plan bookkeeping -------------------------------------------------------------------
    def _set_plan(self, sequence: Sequence[tuple[str, Worker]]) -> None:
        self.plan = [(str(t), w) for t, w in sequence]
        self._plan_ids = {t for t, _ in self.plan}

    def excluded_tasks(self, state: CellState | None = None) -> frozenset[str]:
        """Tasks the current plan leaves out: excluded AND/OR alternatives, never done, never dispatched."""
        done = set(state.done) | set(state.in_progress) if state is not None else self._done
        return frozenset(t for t in self.product.ids if t not in self._plan_ids and t not in done)

    def _reoptimise(self, state: CellState) -> None:
        fixed = set(state.done) | set(state.in_progress)
        front = solve(self.product, self.config, done=fixed, banned=self._banned)
        self.replans += 1
        self.front = front
        if not front.members:
            self._set_plan([])
            return
        # A re-plan keeps the rule (not an index or a plan of the old front).
        again = self.config.get("pick") if str(self.config.get("pick", "")).lower() in RULES else None
        k, rule = pick([m.objectives for m in front.members], again, self.config.get("prefer"))
        self.chosen, self.pick_rule = k, rule
        self._set_plan(front.members[k].sequence)

    # -- planner contract -------------------------------------------------------------------
    def observe(self, event: Event) -> None:
        if isinstance(event, TaskDone):
            self._done.add(event.task)
        elif isinstance(event, TaskFailed):
            self._banned.add((event.task, event.worker))
            self._replan = True
        elif isinstance(event, TaskBlocked):
            self._replan = True

    def decide(self, state: CellState) -> Decision:
        if self._replan:
            self._replan = False
            self._reoptimise(state)
        decision = self._dispatch(state)
        if not decision.assignments and not any(ws.busy for ws in state.workers.values()) and self._open(state):
            # Nothing can start although the plan has tasks left: the plan no longer fits the cell state.
            self._reoptimise(state)
            decision = self._dispatch(state)
        return decision

    def _open(self, state: CellState) -> list[tuple[str, Worker]]:
        remaining = set(state.remaining)
        return [(t, w) for t, w in self.plan if t in remaining]

    def _dispatch(self, state: CellState) -> Decision:
        product = self.product
        cell = product.cell
        left = self._open(state)
        scores = self._scores()
        if not left:
            excluded = sorted(set(state.remaining) - self._plan_ids)
            return Decision((), note="complete" + (": excluded " + ",".join(excluded) if excluded else ""),
                            scores=scores)
        free = set(state.free_workers())
        out: list[Assignment] = []
        if cell.mode == "sequential":
            tid, w = left[0]
            if w in free and rules.may_start(product, state, w, product.task(tid)):
                out.append(Assignment(tid, w))
        else:
            others = rules.occupied(product, state)
            settled: set[str] = set()
            for tid, w in left:
                if w not in free or w in settled:
                    continue
                settled.add(w)
                task = product.task(tid)
                if not rules.may_start(product, state, w, task, taken=out):
                    continue
                if not rules.clear_of(product, w, task, others):  # 001 Eq. (1)
                    continue
                out.append(Assignment(tid, w))
                others.append((w, task))
        started = {a.task for a in out}
        preview = tuple(Assignment(t, w) for t, w in left if t not in started)
        return Decision(tuple(out), preview=preview, scores=scores,
                        cost=scores.get("cost"))

    def _scores(self) -> dict[str, float]:
        if self.front is None or self.chosen is None or not self.front.members:
            return {}
        m = self.front.members[self.chosen]
        return {"profit": m.profit, "cost": m.cost, "time": m.time, "front_size": float(len(self.front.members))}


class MohgwoPlanner(PlanFollower):
    """002's MOHGWO as a planner: the front is solved on ``reset``; one plan of it is followed.

    Configuration (all optional): ``seed``; budget ``population`` (25),
    ``iterations`` (40), ``archive`` (40); model ``selective`` (False: plans
    must complete the product, see :mod:`planner.mohgwo.model`),
    ``transition_time`` t_c (2.0 s), ``robot_complexity_weight`` (1.5),
    ``human_complexity_weight`` (1.0); choice ``pick`` (front index, a plan by
    content such as ``"1R-2H-4R"``, or a rule ``expert`` / ``balanced``) or
    ``prefer`` (``"profit=1,cost=1,time=1"`` or a mapping), default the
    expert rule of :mod:`planner.mohgwo.pick` (002 Sec. IV).
    """

    id = "mohgwo-v1"
    config_keys = MOHGWO_KEYS + (Key("pick", "int", None, 0, 1_000_000, "follow plan K of the front "
                                     "(default: the balanced pick)", nullable=True),)
    produces_front = True

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None:
        super().reset(product, config)
        self._done, self._banned, self._replan, self.replans = set(), set(), False, 0
        problems = check_ratings(product)
        if problems:
            raise ModelError(problems[0])
        self.front = solve(product, self.config)
        objs = [m.objectives for m in self.front.members]
        self.chosen, self.pick_rule = pick(objs, self.config.get("pick"), self.config.get("prefer"),
                                           [m.sequence for m in self.front.members])
        self._set_plan(self.front.members[self.chosen].sequence)
