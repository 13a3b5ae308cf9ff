"""The fast kinematic evaluator against hand-computed timelines."""

from __future__ import annotations

import math

import pytest

from planner.base import PlannerBase
from planner.domain import Assignment, CellSpec, Decision, Product, Task, TaskFailed
from planner.evaluator import evaluate, run_planner
from twin.core.scenario import load


class Scripted(PlannerBase):
    """Dispatches a fixed list of (task, worker) in order, one per free worker."""

    id = "scripted"

    def __init__(self, script, one_at_a_time=False):
        super().__init__()
        self.script = list(script)
        self.one = one_at_a_time
        self.events = []

    def decide(self, state):
        out = []
        for w in state.free_workers():
            for i, (tid, worker) in enumerate(self.script):
                if worker == w and tid in state.remaining:
                    out.append(Assignment(tid, w))
                    self.script.pop(i)
                    break
            if self.one and out:
                break
        return Decision(tuple(out))

    def observe(self, event):
        self.events.append(event)


def _two_task_product(mode="parallel", **task_kw) -> Product:
    cell = CellSpec(human_start=(0.8, 0.0, 0.0), robot_start=(0.3, 0.0, 0.0), mode=mode)
    return Product("two", (
        Task("a", "a", "screw", (0.8, 0.3, 0.0), human_time=6.0, robot_time=2.0, **task_kw),
        Task("b", "b", "screw", (0.3, -0.3, 0.0), human_time=6.0, robot_time=2.0),
    ), cell)


def test_parallel_timeline_is_hand_computed() -> None:
    p = _two_task_product()
    res = evaluate(p, Scripted([("a", "human"), ("b", "robot")]), record_latency=False)
    by = {a["task"]: a for a in res.assignments}
    assert by["a"]["end_s"] == pytest.approx(0.3 / 0.10 + 6.0)  # 001 Table 6 hand speed
    assert by["b"]["end_s"] == pytest.approx(0.3 / 0.05 + 2.0)  # 001 Table 6 end-effector speed
    assert res.makespan_s == pytest.approx(9.0)
    assert res.violations == []


def test_sequential_runs_one_at_a_time() -> None:
    p = _two_task_product(mode="sequential")
    res = evaluate(p, Scripted([("a", "human"), ("b", "robot")], one_at_a_time=True), record_latency=False)
    a, b = res.assignments
    assert b["start_s"] == pytest.approx(a["end_s"])


def test_safety_index_constant_distance() -> None:
    # Both workers stand still 0.5 m apart: S = SR1 / D exactly (001 Eq. 12).
    cell = CellSpec(human_start=(0.5, 0.0, 0.0), robot_start=(0.0, 0.0, 0.0))
    p = Product("still", (Task("a", "a", "screw", (0.5, 0.0, 0.0), human_time=10.0, robot_time=1.0),), cell)
    res = evaluate(p, Scripted([("a", "human")]), record_latency=False)
    assert res.safety_index == pytest.approx(0.15 / 0.5, rel=1e-6)


def test_rusted_screw_uses_sr2() -> None:
    cell = CellSpec(human_start=(0.5, 0.0, 0.0), robot_start=(0.0, 0.0, 0.0))
    p = Product("still", (Task("a", "a", "screw", (0.5, 0.0, 0.0), condition="rusted", human_time=8.0,
                               robot_time=1.0),), cell)
    res = evaluate(p, Scripted([("a", "human")]), record_latency=False)
    assert res.safety_index == pytest.approx(0.25 / 0.5, rel=1e-6)


def test_forbidden_assignments_are_violations() -> None:
    p = _two_task_product(hazardous=True)
    res = evaluate(p, Scripted([("a", "human"), ("b", "robot")]), record_latency=False)
    assert any(v.kind == "hazardous_to_human" and v.task == "a" for v in res.violations)


def test_separation_violation_when_working_close() -> None:
    cell = CellSpec(human_start=(0.5, 0.0, 0.0), robot_start=(0.5, 0.1, 0.0))
    p = Product("close", (
        Task("a", "a", "screw", (0.5, 0.0, 0.0), human_time=5.0, robot_time=5.0),
        Task("b", "b", "screw", (0.5, 0.1, 0.0), human_time=5.0, robot_time=5.0),
    ), cell)
    res = evaluate(p, Scripted([("a", "human"), ("b", "robot")]), record_latency=False)
    assert any(v.kind == "separation" for v in res.violations)


def test_failures_drawn_from_chance_of_failure_return_to_pool() -> None:
    p = _two_task_product()
    p = Product(p.name, (p.tasks[0], Task("b", "b", "part", (0.3, -0.3, 0.0), robot_time=2.0,
                                          chance_of_failure=(1.0, 1.0))), p.cell)

    class Retry(Scripted):
        def decide(self, state):
            d = super().decide(state)
            if not d.assignments and "b" in state.remaining and "human" in state.free_workers():
                return Decision((Assignment("b", "human"),))
            return d

    planner = Retry([("a", "human"), ("b", "robot")])
    res = evaluate(p, planner, failures=True, record_latency=False)
    outcomes = [(a["task"], a["worker"], a["outcome"]) for a in res.assignments]
    assert ("b", "robot", "failed") in outcomes and ("b", "human", "done") in outcomes
    assert any(isinstance(e, TaskFailed) and e.task == "b" for e in planner.events)


def test_greedy_hdd_done_when() -> None:
    res = run_planner(load("hdd").product, "greedy-v1", seed=0)
    assert len(res.assignments) == 14 and res.violations == []
    assert [a["worker"] for a in res.assignments if a["task"] == "2"] == ["robot"]
    assert math.isfinite(res.safety_index)
