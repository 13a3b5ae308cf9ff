"""Planner registry by versioned id, fed by the entry-point group ``hrc_twin.planners``.

Like python-can's interfaces, a planner is a ``"module:Class"`` string imported
only when asked for, so a broken plugin never breaks the others and its
failure names it.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from hrc_errors import UserError
from planner.base import Planner
from planner.plugins import discovered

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


def _discovered() -> dict[str, str]:
    return discovered(GROUP, BUILTIN)


def available_planners() -> list[str]:
    return sorted(_discovered())


def load_class(planner_id: str) -> type:
    table = _discovered()
    if planner_id not in table:
        raise PlannerError(
            f"unknown planner {planner_id!r}; known: {', '.join(sorted(table))}"
        )
    target = table[planner_id]
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
        return getattr(module, attr)
    except Exception as exc:  # noqa: BLE001 - any plugin failure is reported by name
        raise PlannerError(f"planner plugin {planner_id!r} ({target}) failed to load: {exc}") from exc


def make(planner_id: str, product=None, config: Mapping[str, Any] | None = None) -> Planner:
    """Instantiate a planner by id; ``reset`` it when a product is given."""
    planner = load_class(planner_id)()
    if product is not None:
        planner.reset(product, config or {})
    return planner
