"""The ``round`` component: the planner and its human-motion predictor, asked when a worker is free and
something changed (a task started or ended, a veto expired, a re-plan after a stall).

One predictor instance serves the planner and the twin's own forecast, so the logged prediction
error describes the predictor the planner used. What the planner proposes goes through the rule
book's admission (``planner.rules.admit``) before the master dispatches it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

from planner import rules
from planner.domain import Assignment, CellState, Decision, Product
from planner.rules import Violation
from twin.core import events as ev


@dataclass
class RoundResult:
    state: CellState  # what the planner saw
    assignments: list[Assignment]
    refused: list[Violation]
    violations: list[Violation]  # refused plus separation-at-start problems, in that order
    predicted: list[float] | None
    predicted_direction: Any
    record: ev.DecisionMade
    latency_ms: float


class PlannerRound:
    def __init__(self, planner, predictor, product: Product, planner_id: str, predictor_id: str):
        self.planner = planner
        self.predictor = predictor
        self.product = product
        self.planner_id = planner_id
        self.predictor_id = predictor_id
        self.u = None  # the inputs, wired by the diagram (bind): the ledger's view of the cell

    def bind(self, u, send) -> None:  # noqa: ARG002 - the round's decision is read, not sent
        self.u = u

    def decide(self, t: float, round_no: int, forced=None) -> RoundResult:
        """The planner's decision for the round at ``t``, on the cell as its input gives it, through the rule
        book's admission. ``forced`` (``twin.core.master.Forced``, a what-if's) replaces it, or with ``merge``
        only the workers it names."""
        state = self.u.cell_state(t)
        wall = time.perf_counter()
        if forced is not None and not forced.merge:
            decision = Decision(tuple(forced.assignments), note="forced by a what-if")
        else:
            decision = self.planner.decide(state)
            if forced is not None:
                workers = {a.worker for a in forced.assignments}
                tasks = {a.task for a in forced.assignments}
                kept = tuple(a for a in decision.assignments if a.worker not in workers and a.task not in tasks)
                decision = replace(decision, assignments=(*forced.assignments, *kept),
                                   note=f"{decision.note}; what-if: {', '.join(f'{a.task}={a.worker}' for a in forced.assignments)}".lstrip("; "))
        latency_ms = (time.perf_counter() - wall) * 1e3
        product = self.product
        assignments, refused = rules.admit(product, state, decision.assignments, blocked=state.blocked)
        violations = refused + rules.separation_at_start(product, state, assignments)
        predicted = None
        predicted_dir = None
        human_task = next((a.task for a in assignments if a.worker == "human"), None)
        if human_task is not None and self.predictor is not None:
            pred = self.predictor.predict(state, human_task, product)
            predicted = [float(x) for x in pred.position]
            predicted_dir = pred.direction
        elif human_task is not None:
            predicted = list(product.task(human_task).position)  # 'none': the hand stays at the task
        if predicted is None and decision.predicted_human is not None:
            predicted = [float(x) for x in decision.predicted_human]
        record = ev.DecisionMade(
            round=round_no, planner=self.planner_id,
            decision=[{"task": a.task, "worker": a.worker} for a in assignments],
            preview=[{"task": a.task, "worker": a.worker} for a in decision.preview],
            cost=decision.cost, predicted_human=predicted, predictor=self.predictor_id,
            predicted_direction=predicted_dir, scores={k: float(v) for k, v in dict(decision.scores).items()},
            note=decision.note,
        )
        return RoundResult(state, assignments, refused, violations, predicted, predicted_dir, record, latency_ms)

    def observe(self, event) -> None:
        self.planner.observe(event)
