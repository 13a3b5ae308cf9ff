"""Planner registry by versioned id, fed by the entry-point group ``hrc_twin.planners``.

A planner is a ``"module:Class"`` string imported only when asked for (``planner.plugins.load``), so a
broken plugin never breaks the others and its failure names it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hrc_errors import UserError
from planner.base import Planner
from planner.plugins import discovered, load

GROUP = "hrc_twin.planners"

# Built-ins are listed here too so a source checkout works without installing.
BUILTIN: dict[str, str] = {
    "greedy-v1": "planner.baselines:GreedyPlanner",
    "random-v1": "planner.baselines:RandomPlanner",
    "rhc-v1": "planner.rhc:RHCPlanner",
    "stackelberg-v1": "planner.stackelberg:StackelbergPlanner",
    "nongame-v1": "planner.stackelberg:NonGamePlanner",
    "fdsp-v1": "planner.fdsp:FDSPPlanner",
    "mohgwo-v1": "planner.mohgwo.planner:MohgwoPlanner",
    "fixed-plan-v1": "planner.fixed_plan:FixedPlanPlanner",
}


class PlannerError(UserError):
    """A planner id is unknown or its plugin failed to load."""


def available_planners(evaluator: bool = False) -> list[str]:
    """Registered planner ids; ``evaluator``: only those that plan in the kinematic evaluator (not a planner
    that declares ``needs_twin``, e.g. one that rolls its options forward in the twin)."""
    ids = sorted(discovered(GROUP, BUILTIN))
    if evaluator:
        ids = [i for i in ids if not getattr(load_class(i), "needs_twin", False)]
    return ids


def load_class(planner_id: str) -> type:
    return load(GROUP, planner_id, BUILTIN, "planner", PlannerError)


def make(planner_id: str, product=None, config: Mapping[str, Any] | None = None) -> Planner:
    """Instantiate a planner by id; ``reset`` it when a product is given."""
    planner = load_class(planner_id)()
    if product is not None:
        planner.reset(product, config or {})
    return planner
