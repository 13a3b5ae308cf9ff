"""``lookahead-v1``: a planner that asks the twin what each of its best options would lead to.

At every round it takes the top-k decisions of a base planner (``base``, default ``rhc-v1``): the base's own
decision, then the base's decision with the pairings of the ones before taken out of the round (``blocked``),
and so on, the base's preference order. The twin forks itself per candidate (:mod:`twin.core.context`), rolls it
forward with recording off for ``horizon_s`` simulated seconds (or to the end) with the base deciding the
later rounds, and the candidate with the least

    makespan-to-go + stop_penalty_s * protective stops + stop_time_weight * time in stop
                   + violation_penalty_s * safety violations

wins (ties: the base's order). Makespan-to-go of a branch cut at the horizon is the horizon plus a kinematic
estimate of the work it leaves (:meth:`twin.core.orchestrator.Twin.remaining_estimate`). The twin's physics, SSM
slow-downs, protective stops and screwdriver faults are all in the branches -- what the kinematic evaluator
cannot know. Deterministic: the branches are.

It runs only in the twin (``twin run``): in the kinematic evaluator there is no twin to ask, and it says so.
Its decision time, branches included, is the round's planner latency; the candidates' scores go to the
decision record.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from planner.base import PlannerBase, can_fork
from planner.config_keys import Key
from planner.domain import CellState, Decision, Event, Product
from planner.registry import PlannerError, make

OWN_KEYS = ("base", "k", "horizon_s", "stop_penalty_s", "stop_time_weight", "violation_penalty_s", "base_config")


class LookaheadPlanner(PlannerBase):
    """Top-k decisions of a base planner, each rolled forward in a fork of the twin; the cheapest wins."""

    id = "lookahead-v1"
    needs_twin = True
    config_keys = (
        Key("base", "str", "rhc-v1", help="the planner whose top-k decisions are tried (its state is this one's)"),
        Key("k", "int", 3, 1, 8, "candidate decisions per round"),
        Key("horizon_s", "float", 30.0, 0.1, 3600.0, "simulated seconds each branch is rolled forward"),
        Key("stop_penalty_s", "float", 10.0, 0.0, 1000.0, "seconds charged per protective stop in a branch"),
        Key("stop_time_weight", "float", 1.0, 0.0, 100.0, "seconds charged per second in stop"),
        Key("violation_penalty_s", "float", 5.0, 0.0, 1000.0, "seconds charged per safety violation"),
        Key("base_config", "table", None, help="the base planner's own options", nullable=True),
    )

    def __init__(self) -> None:
        super().__init__()
        self.base: Any = None
        self.twin: Any = None  # what the twin offers (attach_twin): branches of the pending round
        self.branches = 0  # rolled-forward branches (the summary's lookahead figures)

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None:
        super().reset(product, config)
        c = self.config
        self.base_id = str(c.get("base", "rhc-v1"))
        if self.base_id == self.id:
            raise PlannerError("lookahead-v1: config.base: cannot be lookahead-v1 itself")
        self.k = int(c.get("k", 3))
        self.horizon_s = float(c.get("horizon_s", 30.0))
        self.penalties = (float(c.get("stop_penalty_s", 10.0)), float(c.get("stop_time_weight", 1.0)),
                          float(c.get("violation_penalty_s", 5.0)))
        self.base = make(self.base_id)
        if not can_fork(self.base):
            raise PlannerError(f"lookahead-v1: config.base: {self.base_id} has no snapshot()/restore(), so the "
                               "twin cannot fork a run it plans")
        self.base.reset(product, self.branch_config())

    # -- what the twin asks -------------------------------------------------------------------------------
    def attach_twin(self, twin) -> None:
        """The twin's offer: ``twin.branches(alternatives, horizon_s) -> [kpis]`` for the pending round."""
        self.twin = twin

    def branch_planner(self):
        """A planner of the base's kind for the twin's branches (it takes this planner's snapshot)."""
        return make(self.base_id)

    def branch_config(self) -> dict[str, Any]:
        """The base's configuration: the run's own (seed, predictor, ...) less lookahead's keys, plus
        ``base_config``."""
        own = {k: v for k, v in self.config.items() if k not in OWN_KEYS}
        return {**own, **dict(self.config.get("base_config") or {})}

    # -- the planner contract -------------------------------------------------------------------------------
    def decide(self, state: CellState) -> Decision:
        if self.twin is None:
            raise PlannerError("lookahead-v1: it rolls candidate decisions forward in the twin, and the kinematic "
                               "evaluator has none: run it with `twin run` (or plan with its base, -p "
                               f"{self.base_id})")
        candidates = self._candidates(state)
        if len(candidates) < 2:
            return candidates[0] if candidates else Decision(())
        results = self.twin.branches([c.assignments for c in candidates], self.horizon_s)
        self.branches += len(candidates)
        stop_s, stop_w, viol_s = self.penalties
        costs = [r["makespan_to_go_s"] + stop_s * r["protective_stops"] + stop_w * r["time_in_stop_s"]
                 + viol_s * r["violations"] for r in results]
        best = min(range(len(candidates)), key=lambda i: (costs[i], i))
        scores = {f"cand{i}_cost_s": round(c, 6) for i, c in enumerate(costs)}
        scores.update({f"cand{i}_stops": float(r["protective_stops"]) for i, r in enumerate(results)})
        scores["chosen"] = float(best)
        label = "; ".join(f"{i}: " + (",".join(f"{a.task}={a.worker}" for a in c.assignments) or "wait")
                          for i, c in enumerate(candidates))
        chosen = candidates[best]
        return replace(chosen, scores={**dict(chosen.scores), **scores},
                       note=f"lookahead-v1 over {self.base_id}: candidates {label}; chose {best}")

    def _candidates(self, state: CellState) -> list[Decision]:
        """The base's top-k distinct decisions: each next one with the previous ones' pairings out of the round.
        The base is asked on a copy of its state; it keeps the state its own first answer leaves."""
        before = self._copy(self.base.snapshot())
        first = self.base.decide(state)
        after = self._copy(self.base.snapshot())
        out = [first] if first.assignments else []
        blocked = set(state.blocked)
        seen = {tuple(first.assignments)}
        last = first
        for _ in range(self.k - 1):
            if not last.assignments:
                break
            blocked |= {(a.task, a.worker) for a in last.assignments}
            self.base.restore(self._copy(before))
            last = self.base.decide(replace(state, blocked=frozenset(blocked)))
            key = tuple(last.assignments)
            if last.assignments and key not in seen:
                seen.add(key)
                out.append(last)
        self.base.restore(after)
        return out

    def _copy(self, state: dict[str, Any]) -> dict[str, Any]:
        """A deep copy of the base's state that shares the product and the predictor."""
        shared = [self.product, *self.product.tasks, self.config.get("predictor_instance")]
        return copy.deepcopy(state, {id(o): o for o in shared if o is not None})

    def observe(self, event: Event) -> None:
        self.base.observe(event)

    # The run state is the base's: a fork of the twin restores it into the branch's base planner.
    def snapshot(self) -> dict[str, Any]:
        return self.base.snapshot()

    def restore(self, state: Mapping[str, Any]) -> None:
        self.base.restore(state)

    def summary_extra(self) -> dict[str, Any]:
        return {"lookahead": {"base": self.base_id, "k": self.k, "horizon_s": self.horizon_s,
                              "branches": self.branches}}
