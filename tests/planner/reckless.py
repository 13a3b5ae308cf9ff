"""Planners that break the contract on purpose, for the checker's own tests."""

from __future__ import annotations

from planner.base import NotApplicable, PlannerBase
from planner.domain import Assignment, CellState, Decision


class RecklessPlanner(PlannerBase):
    """Gives the human the first remaining task, hazardous or not."""

    id = "reckless-test"

    def decide(self, state: CellState) -> Decision:
        if state.workers["human"].busy or not state.remaining:
            return Decision(())
        return Decision((Assignment(state.remaining[0], "human"),))


class PickyPlanner(PlannerBase):
    id = "picky-test"

    def reset(self, product, config=None) -> None:
        raise NotApplicable("only plans products it likes")
