"""One conformance suite for every registered planner: ``planner.check.check_planner`` on every shipped
scenario and on generated products, plus the timeline checks only the suite makes.

A planner joins by registering (entry-point group ``hrc_twin.planners``). It may
give the suite the configuration it needs through a ``conformance_config``
classmethod, or decline a product by raising ``NotApplicable`` from ``reset``.
"""

from __future__ import annotations

import pytest

from planner.base import NotApplicable
from planner.check import PlannerCheckError, check_planner
from planner.evaluator import evaluate
from planner.registry import available_planners, load_class
from planner.rules import may_do, unreachable
from twin.apps.generate import generated_products
from twin.core.scenario import load, shipped_names

SEEDS = (0, 1)


@pytest.mark.parametrize("scenario", shipped_names())
@pytest.mark.parametrize("planner_id", available_planners(evaluator=True))
def test_conformance(planner_id: str, scenario: str) -> None:
    product = load(scenario).product
    report = check_planner(planner_id, [product], seeds=SEEDS[:1])
    if not report.runs:
        pytest.skip(f"{planner_id} not applicable to {scenario}: {report.skipped}")
    # Timeline: precedence (000 Eq. 7) holds in time and every worker may do what it did.
    cls = load_class(planner_id)
    config = {"seed": 0, **(cls.conformance_config(product, 0) if hasattr(cls, "conformance_config") else {})}
    planner = cls()
    planner.reset(product, config)
    res = evaluate(product, planner, planner_id=planner_id, record_latency=False)
    done = {a["task"] for a in res.assignments if a["outcome"] == "done"}
    fn = getattr(planner, "excluded_tasks", None)
    excluded = set(unreachable(product, done)) | (set(fn()) if fn else set())
    end = {a["task"]: a["end_s"] for a in res.assignments if a["outcome"] == "done"}
    for a in res.assignments:
        for p in product.task(a["task"]).after:
            if p in excluded:
                continue
            assert p in end and end[p] <= a["start_s"] + 1e-9, f"{a['task']} started before {p} ended"
        assert may_do(a["worker"], product.task(a["task"]), product.cell), a


@pytest.mark.parametrize("planner_id", available_planners(evaluator=True))
def test_other_seed_also_conforms(planner_id: str) -> None:
    check_planner(planner_id, [load("hdd").product], seeds=SEEDS[1:])


@pytest.mark.parametrize("planner_id", available_planners(evaluator=True))
def test_conforms_on_generated_products(planner_id: str) -> None:
    report = check_planner(planner_id, generated_products(sizes=(7,), seeds=(3,)), seeds=(0,), determinism=False)
    assert report.runs >= 1


def test_the_checker_catches_a_rule_breaking_planner(monkeypatch) -> None:
    """check_planner fails a planner that hands the human a hazardous task (000 Eq. 6)."""
    from planner import registry

    monkeypatch.setitem(registry.BUILTIN, "reckless-test", "reckless:RecklessPlanner")
    with pytest.raises(PlannerCheckError, match="hazardous_to_human"):
        check_planner("reckless-test", [load("toybox").product], seeds=(0,))


def test_not_applicable_is_reported_not_failed(monkeypatch) -> None:
    from planner import registry

    monkeypatch.setitem(registry.BUILTIN, "picky-test", "reckless:PickyPlanner")
    report = check_planner("picky-test", [load("toybox").product], seeds=(0,))
    assert report.runs == 0 and report.skipped and isinstance(NotApplicable("x"), Exception)
