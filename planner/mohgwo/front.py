"""Solve a product into a sorted Pareto front of plans (task ids and workers)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from planner.domain import Product, Worker
from planner.mohgwo.model import Model, build
from planner.mohgwo.optimizer import Budget, optimise

MODEL_KEYS = ("selective", "transition_time", "robot_complexity_weight", "human_complexity_weight")
BUDGET_KEYS = ("population", "iterations", "archive")


@dataclass(frozen=True)
class Member:
    """One plan of the front: the sequence with workers, its objectives and its four vectors."""

    sequence: tuple[tuple[str, Worker], ...]
    profit: float
    cost: float
    time: float
    vectors: Mapping[str, list] = field(default_factory=dict)
    excluded: tuple[str, ...] = ()

    @property
    def objectives(self) -> tuple[float, float, float]:
        return (self.profit, self.cost, self.time)

    def label(self) -> str:
        """``1R-2H-4R``: task ids with R(obot) / H(uman)."""
        return "-".join(f"{t}{'R' if w == 'robot' else 'H'}" for t, w in self.sequence)

    def to_json(self) -> dict[str, Any]:
        return {
            "sequence": [{"task": t, "worker": w} for t, w in self.sequence],
            "objectives": {"profit": self.profit, "cost": self.cost, "time": self.time},
            "excluded": list(self.excluded),
            "vectors": dict(self.vectors),
        }


@dataclass(frozen=True)
class Front:
    """A solved front with what produced it."""

    members: tuple[Member, ...]
    seed: int
    budget: Budget
    model: Model
    settings: Mapping[str, Any]

    def budget_json(self) -> dict[str, int]:
        b = self.budget
        return {"population": b.population, "iterations": b.iterations, "archive": b.archive,
                "evaluations": b.evaluations}


def budget_from(config: Mapping[str, Any]) -> Budget:
    kw = {k: int(config[k]) for k in BUDGET_KEYS if k in config}
    for k, v in kw.items():
        if v < 1:
            raise ValueError(f"mohgwo: {k} must be >= 1, got {v}")
    return Budget(**kw)


def model_from(product: Product, config: Mapping[str, Any], done: Iterable[str] = (),
               banned: Iterable[tuple[str, Worker]] = ()) -> Model:
    kw = {k: config[k] for k in MODEL_KEYS if k in config}
    return build(product, done=done, banned=banned, **kw)


def solve(product: Product, config: Mapping[str, Any] | None = None, *, done: Iterable[str] = (),
          banned: Iterable[tuple[str, Worker]] = ()) -> Front:
    """Optimise ``product`` (minus ``done``) and return the front in display order.

    Display order: profit descending, then cost, then time ascending, then the
    plan label -- stable for a seed, so ``--pick K`` means the same plan twice.
    """
    config = dict(config or {})
    seed = int(config.get("seed", 0))
    budget = budget_from(config)
    model = model_from(product, config, done, banned)
    wolves = optimise(model, budget, seed)
    members = []
    for w in wolves:
        chosen = {j for j, _ in w.plan}
        members.append(Member(
            sequence=tuple((model.ids[j], wk) for j, wk in w.plan),
            profit=round(w.objectives[0], 9),
            cost=round(w.objectives[1], 9),
            time=round(w.objectives[2], 9),
            vectors=w.vectors(model),
            excluded=tuple(model.ids[j] for j in range(model.m) if j not in chosen),
        ))
    members.sort(key=lambda m: (-m.profit, m.cost, m.time, m.label()))
    settings = {k: config[k] for k in MODEL_KEYS if k in config}
    return Front(tuple(members), seed, budget, model, settings)
