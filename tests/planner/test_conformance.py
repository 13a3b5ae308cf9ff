"""One conformance suite for every registered planner on every shipped scenario.

A planner joins by registering (entry-point group ``hrc_twin.planners``). It may
give the suite the configuration it needs through a ``conformance_config``
classmethod, or decline a product by raising ``NotApplicable`` from ``reset``.
"""

from __future__ import annotations

import pytest

from planner.base import NotApplicable
from planner.evaluator import evaluate
from planner.registry import available_planners, load_class
from planner.rules import RULE_KINDS, exclusive, may_do, unreachable
from twin.scenario import load, shipped_names

SEEDS = (0, 1)


def _run(planner_id: str, scenario: str, seed: int):
    product = load(scenario).product
    cls = load_class(planner_id)
    config = {"seed": seed}
    if hasattr(cls, "conformance_config"):
        config.update(cls.conformance_config(product, seed))
    planner = cls()
    try:
        planner.reset(product, config)
    except NotApplicable as exc:
        pytest.skip(f"{planner_id} not applicable to {scenario}: {exc}")
    return product, planner, evaluate(product, planner, planner_id=planner_id, seed=seed, record_latency=False)


def _excluded(planner, product, res) -> set[str]:
    """Tasks legitimately left undone: AND/OR alternatives ruled out by what was done (002 Eq. 16),
    and what a selective planner declared excluded."""
    done = {a["task"] for a in res.assignments if a["outcome"] == "done"}
    fn = getattr(planner, "excluded_tasks", None)
    return set(unreachable(product, done)) | (set(fn()) if fn else set())


@pytest.mark.parametrize("scenario", shipped_names())
@pytest.mark.parametrize("planner_id", available_planners())
def test_conformance(planner_id: str, scenario: str) -> None:
    product, planner, res = _run(planner_id, scenario, SEEDS[0])
    excluded = _excluded(planner, product, res)
    assert not [v for v in res.violations if v.kind in RULE_KINDS], res.violations
    assert res.end_reason == "finished", res.end_reason
    done_order = [a["task"] for a in res.assignments if a["outcome"] == "done"]
    # Finishes: every task done exactly once, except alternatives the planner excluded.
    assert len(done_order) == len(set(done_order))
    assert set(done_order) | excluded == set(product.ids), f"undone: {set(product.ids) - set(done_order) - excluded}"
    assert not (set(done_order) & excluded)
    # Never both of two alternatives.
    for i, a in enumerate(done_order):
        for b in done_order[i + 1:]:
            assert not exclusive(product.task(a), product.task(b)), f"{a} and {b} are alternatives"
    # Precedence (000 Eq. 7): a task starts only after its predecessors ended.
    end = {a["task"]: a["end_s"] for a in res.assignments if a["outcome"] == "done"}
    for a in res.assignments:
        for p in product.task(a["task"]).after:
            if p in excluded:
                continue
            assert p in end and end[p] <= a["start_s"] + 1e-9, f"{a['task']} started before {p} ended"
        task = product.task(a["task"])
        # Never a hazardous task to the human (000 Eq. 6); never a rusted screw to the cobot (001 Sec. 3.1.1).
        assert may_do(a["worker"], task, product.cell), a
    # Deterministic for a seed.
    _, _, again = _run(planner_id, scenario, SEEDS[0])
    assert again.assignments == res.assignments
    assert again.makespan_s == res.makespan_s


@pytest.mark.parametrize("planner_id", available_planners())
def test_other_seed_also_conforms(planner_id: str) -> None:
    product, planner, res = _run(planner_id, "hdd", SEEDS[1])
    assert not [v for v in res.violations if v.kind in RULE_KINDS] and res.end_reason == "finished"
    assert {a["task"] for a in res.assignments if a["outcome"] == "done"} | _excluded(planner, product, res) == set(product.ids)
