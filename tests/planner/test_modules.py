"""The module rule of 000 (Sec. V, Case II): a started module is finished before the next one starts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.domain import CellSpec, Product, Task
from planner.evaluator import run_planner
from planner.modules import finish_modules, module_allows, module_allows_mask, module_masks, open_modules
from planner.registry import PlannerError, make
from twin.core.scenario import load


def _product(finish: bool) -> Product:
    tasks = (
        Task("a1", "a1", "screw", (0.40, 0.00, 0.0), module="A", human_time=6.0, robot_time=6.0),
        Task("b1", "b1", "screw", (0.42, 0.00, 0.0), module="B", human_time=6.0, robot_time=6.0),
        Task("a2", "a2", "screw", (0.70, 0.20, 0.0), module="A", human_time=6.0, robot_time=6.0),
        Task("b2", "b2", "screw", (0.44, 0.00, 0.0), module="B", human_time=6.0, robot_time=6.0),
        Task("x", "x", "screw", (0.46, 0.00, 0.0), human_time=6.0, robot_time=6.0),
    )
    return Product("mods", tasks, CellSpec(mode="sequential", finish_modules=finish, human_start=(0.39, 0.0, 0.0),
                                             robot_start=(0.9, 0.6, 0.3)))


def _modules_in_order(product: Product, order: list[str]) -> list[str]:
    runs: list[str] = []
    for tid in order:
        m = product.task(tid).module
        if m and (not runs or runs[-1] != m):
            runs.append(m)
    return runs


def test_open_modules_and_the_rule_on_ids_and_masks() -> None:
    p = _product(True)
    assert open_modules(p, []) == frozenset()
    assert open_modules(p, ["a1"]) == {"A"}
    assert open_modules(p, ["a1", "a2"]) == frozenset()      # finished modules are closed
    assert module_allows(p.task("b1"), p, ["a1"]) is False
    assert module_allows(p.task("a2"), p, ["a1"]) is True
    assert module_allows(p.task("x"), p, ["a1"]) is True      # a task without a module is outside the rule
    assert module_allows(p.task("b1"), p, ["a1", "a2"]) is True
    own, masks = module_masks(p)
    rng = np.random.default_rng(3)
    for _ in range(200):                                      # the mask form is the same rule
        taken = [t.id for t in p.tasks if rng.random() < 0.5]
        bits = sum(1 << p.index(t) for t in taken)
        for i, t in enumerate(p.tasks):
            assert module_allows_mask(own[i], masks, bits) == module_allows(t, p, taken)


def test_rhc_honours_the_rule_only_when_asked() -> None:
    for finish in (False, True):
        p = _product(finish)
        res = run_planner(p, "rhc-v1", config={"horizon": 3})
        assert res.finished and not res.violations
        runs = _modules_in_order(p, [a["task"] for a in res.assignments])
        if finish:
            assert runs == sorted(set(runs), key=runs.index) and len(runs) == 2   # each module once
        else:
            assert len(runs) > 2                               # a1 b1 b2 ... a2: A is interrupted
    # The planner option switches the rule on in a cell without it; it cannot lift a cell's rule.
    on = run_planner(_product(False), "rhc-v1", config={"finish_modules": True})
    assert len(_modules_in_order(_product(False), [a["task"] for a in on.assignments])) == 2
    with pytest.raises(PlannerError, match="finish_modules"):
        make("rhc-v1", _product(True), {"finish_modules": "yes"})
    assert finish_modules(_product(True), {"finish_modules": False}) is True
    assert finish_modules(_product(False), {}) is False


def test_hdd_modules_one_at_a_time_as_000_case_ii() -> None:
    """000 Sec. V Case II: the paper's sequence and the robot's tasks, one module at a time."""
    product = load("hdd").product
    assert product.cell.finish_modules
    res = run_planner(product, "rhc-v1", config={"horizon": 3, "predictor": "rule-v1"})
    order = [f"{a['task']}{a['worker'][0].upper()}" for a in res.assignments]
    assert order == "1H 2R 4H 3H 5R 6H 9H 8R 7H 10R 11H 13H 12R 14H".split()   # 000 Fig. 13 captions
    assert _modules_in_order(product, [a["task"] for a in res.assignments]) == ["Actuator", "Platter", "Chip"]
    off = dataclasses.replace(product, cell=dataclasses.replace(product.cell, finish_modules=False))
    res_off = run_planner(off, "rhc-v1", config={"horizon": 3, "predictor": "rule-v1"})
    assert len(_modules_in_order(off, [a["task"] for a in res_off.assignments])) > 3


def test_rule_book_admits_by_the_module_rule_for_every_planner() -> None:
    from planner import rules
    from planner.domain import Assignment, CellState, WorkerState

    p = _product(True)
    state = CellState(t=0.0, done=frozenset({"a1"}), remaining=("b1", "a2", "b2", "x"),
                      workers={"human": WorkerState(False, (0.4, 0.0, 0.0)), "robot": WorkerState(False, (0.9, 0.6, 0.3))})
    v = rules.admission(p, state, "human", "b1")
    assert v is not None and v.kind == rules.ViolationKind.MODULE
    assert rules.admission(p, state, "human", "a2") is None and rules.admission(p, state, "human", "x") is None
    assert {t.id for t in rules.available_now(p, state)} == {"a2", "x"}
    assert rules.admit(p, state, [Assignment("b2", "robot")])[1][0].kind == rules.ViolationKind.MODULE
    # Planners that only ask the rule book finish one module at a time too.
    hdd = load("hdd").product
    for pid in ("greedy-v1", "stackelberg-v1"):
        res = run_planner(hdd, pid, config={})
        assert res.finished and not res.violations, (pid, res.violations)
        assert len(_modules_in_order(hdd, [a["task"] for a in res.assignments])) == 3, pid
