"""``fixed-plan-v1``: follow a plan file; re-plan the rest with MOHGWO after a failure.

``config["plan"]`` is a path to a plan file or the plan dictionary itself
(:mod:`planner.plan_file`); without one, MOHGWO's balanced plan for the
product is followed. The same MOHGWO settings as ``mohgwo-v1`` apply to
re-planning. A plan that does not fit the product raises
:class:`planner.plan_file.PlanError` (one line naming the file and field), and so
does one that leaves tasks undone (neither in the sequence nor ruled out by its
AND/OR choices) unless ``config["allow_partial"]`` is true; the run's summary
then says ``plan_partial`` and lists ``plan_missing``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from planner import plan_file
from planner.config_keys import MOHGWO_KEYS, Key
from planner.domain import Product
from planner.mohgwo.planner import PlanFollower


class FixedPlanPlanner(PlanFollower):
    """Follows ``config["plan"]`` in order; see :class:`planner.mohgwo.planner.PlanFollower`."""

    id = "fixed-plan-v1"
    config_keys = (
        Key("plan", "str|table", None, help="plan file (twin run --plan) or the plan object", nullable=True),
        Key("allow_partial", "bool", False, help="run a plan that leaves tasks undone (twin run --allow-partial)"),
    ) + MOHGWO_KEYS

    @classmethod
    def conformance_config(cls, product: Product, seed: int) -> dict[str, Any]:
        """A plan for ``product`` from MOHGWO's default (expert) choice."""
        from planner.mohgwo.front import solve
        from planner.mohgwo.pick import pick

        front = solve(product, {"seed": seed})
        k, rule = pick([m.objectives for m in front.members])
        m = front.members[k]
        return {"plan": plan_file.to_json(
            m.sequence, scenario=product.name, planner="mohgwo-v1", seed=seed, budget=front.budget_json(),
            pick={"rule": rule, "index": k, "weights": None},
            objectives={"profit": m.profit, "cost": m.cost, "time": m.time}, excluded=m.excluded,
            vectors=m.vectors)}

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None:
        super().reset(product, config)
        self._done, self._banned, self._replan, self.replans = set(), set(), False, 0
        source = self.config.get("plan")
        if source is None:
            # No plan given: plan once with MOHGWO (balanced pick) and follow that, as a plan file would be.
            source = self.conformance_config(product, int(self.config.get("seed", 0)))["plan"]
        partial = bool(self.config.get("allow_partial", False))
        self.plan_source = plan_file.read(source, product, allow_partial=partial)
        self.plan_missing = plan_file.missing(self.plan_source, product)
        self._set_plan(self.plan_source.sequence)

    def summary_extra(self) -> dict[str, Any]:
        """What the run summary records about the plan: partial (``allow_partial``) and what it left out."""
        return {"plan_partial": bool(self.plan_missing), "plan_missing": list(self.plan_missing)}
