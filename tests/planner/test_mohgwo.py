"""MOHGWO (002): model against hand values, decoder feasibility, archive properties, picking, plan files."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from planner import plan_file
from planner.domain import CellSpec, Product, Task
from planner.evaluator import evaluate
from planner.fixed_plan import FixedPlanPlanner
from planner.mohgwo.encoding import decode
from planner.mohgwo.front import solve
from planner.mohgwo.model import ModelError, build, complexity, ergonomics, goal_reached, restrict
from planner.mohgwo.optimizer import Budget, dominates, optimise
from planner.mohgwo.pick import PickError, parse_prefer, pick
from planner.mohgwo.planner import MohgwoPlanner
from planner.rules import RULE_KINDS, may_do
from twin.core.scenario import load, shipped_names

HARD = {"shape": "asymmetric", "weight": "heavy", "grasp": "high", "tool": "specialized", "operation": "high",
        "force": "high", "accuracy": "high", "accessibility": "deep"}        # 002 Table I: 28.3
MID = {"shape": "semi-symmetric", "weight": "moderate", "grasp": "moderate", "tool": "common",
       "operation": "moderate", "force": "moderate", "accuracy": "moderate", "accessibility": "moderate"}  # 19.0
BAD = {"intensity": "hard", "duration": "long", "efforts": "high", "posture": "bad", "speed": "fast"}  # 72
SOME = {"intensity": "kind of hard", "duration": "fair", "efforts": "very low", "posture": "good"}       # 2.25


def four_tasks(**cell) -> Product:
    """a -> (b XOR c) -> d, with d an OR node after b or c."""
    def t(i, **kw):
        return Task(id=i, name=i, kind="part", position=(0.45, 0.05 * "abcd".index(i), 0.05), **kw)
    return Product("four", (
        t("a", human_time=5.0, robot_time=4.0, value=1.0, complexity=HARD, strain=BAD),
        t("b", human_time=3.0, robot_time=6.0, value=10.0, complexity=MID, strain=SOME, after=("a",),
          exclusive_with=("c",)),
        t("c", human_time=4.0, robot_time=5.0, value=7.0, after=("a",)),
        t("d", human_time=2.0, robot_time=3.0, value=20.0, strain=SOME, after_any=("b", "c"), hazardous=True),
    ), CellSpec(mode="sequential", **cell))


def test_table_values_eq1_eq2() -> None:
    p = four_tasks()
    assert complexity(p.task("a")) == pytest.approx(1.4 + 2.4 + 4.0 + 3.0 + 6.5 + 4.0 + 5.0 + 2.0)
    assert complexity(p.task("b")) == pytest.approx(1.2 + 2.2 + 3.5 + 2.0 + 4.5 + 2.0 + 2.0 + 1.6)
    assert complexity(p.task("c")) == pytest.approx(10.0)          # unrated: lowest level of every criterion
    assert ergonomics(p.task("a")) == pytest.approx(6.0 * 2.0 * 2.0 * 2.0 * 1.5)
    assert ergonomics(p.task("b")) == pytest.approx(3.0 * 1.5 * 0.5 * 1.0)
    assert ergonomics(p.task("c")) == 1.0
    with pytest.raises(ModelError, match=r"b\.complexity\.grasp: unknown level 'slippery'"):
        complexity(replace(p.task("b"), complexity={"grasp": "slippery"}))


def test_objectives_match_hand_computation() -> None:
    m = build(four_tasks(), transition_time=2.0, robot_complexity_weight=1.5, human_complexity_weight=1.0)
    j = {tid: i for i, tid in enumerate(m.ids)}
    plan = [(j["a"], "robot"), (j["b"], "human"), (j["d"], "robot")]
    f1, f2, f3 = m.objectives(plan)
    assert f1 == pytest.approx(1.0 + 10.0 + 20.0)                                  # Eq. (3)
    assert f2 == pytest.approx(1.5 * 28.3 + (19.0 + 2.25) + 1.5 * 10.0)            # Eq. (4)
    assert f3 == pytest.approx(4.0 + 3.0 + 3.0 + 2 * 2.0)                          # Eq. (5): two hand-overs
    assert m.violations(plan) == []
    assert m.c_h[j["d"]] == math.inf                                                # Eq. (13): hazardous
    e, f = m.matrices()                                                            # Eq. (16), (17)
    assert e[j["b"]][j["c"]] == e[j["c"]][j["b"]] == -1 and sum(map(sum, e)) == -2
    assert f[j["a"]][j["b"]] == f[j["a"]][j["c"]] == f[j["b"]][j["d"]] == f[j["c"]][j["d"]] == 1
    assert sum(map(sum, f)) == 4
    # Eq. (8) exclusivity, Eq. (9) OR precedence, Eq. (13) allocation are each caught.
    assert any("Eq. (8)" in v for v in m.violations([(j["a"], "robot"), (j["b"], "human"), (j["c"], "human")]))
    assert any("Eq. (9)" in v for v in m.violations([(j["a"], "robot"), (j["d"], "robot")]))
    assert any("Eq. (13)" in v for v in m.violations([(j["a"], "robot"), (j["c"], "human"), (j["d"], "human")]))
    assert any("goal" in v for v in m.violations([(j["a"], "robot"), (j["b"], "human")]))


def _brute_front(m) -> set[tuple[float, float, float]]:
    plans = []
    for r in range(1, m.m + 1):
        for order in itertools.permutations(range(m.m), r):
            for workers in itertools.product(("robot", "human"), repeat=r):
                plan = list(zip(order, workers, strict=True))
                if not m.violations(plan):
                    plans.append(m.objectives(plan))
    mins = [(-a, b, c) for a, b, c in plans]
    return {tuple(round(x, 6) for x in (-f[0], f[1], f[2])) for f in mins if not any(dominates(g, f) for g in mins)}


@pytest.mark.parametrize("selective", [False, True])
def test_front_equals_brute_force_on_small_graph(selective: bool) -> None:
    p = four_tasks()
    truth = _brute_front(build(p, selective=selective))
    front = solve(p, {"seed": 3, "selective": selective})
    found = {tuple(round(x, 6) for x in mem.objectives) for mem in front.members}
    assert found == truth


def _check_plan_against_product(product: Product, sequence, selective: bool) -> None:
    """Eq. (6)-(15) straight from the scenario's fields, independent of the model code."""
    done: list[str] = []
    for tid, w in sequence:
        t = product.task(tid)
        assert tid not in done                                                       # Eq. (6)
        assert not set(t.exclusive_with) & set(done)                                 # Eq. (8)
        assert not any(tid in product.task(d).exclusive_with for d in done)
        assert all(a in done for a in t.after)                                       # Eq. (9), AND
        assert not t.after_any or any(a in done for a in t.after_any)                # Eq. (9), OR
        assert may_do(w, t, product.cell)                                            # Eq. (12)-(14)
        done.append(tid)
    assert done                                                                      # Eq. (7)
    if not selective:
        assert goal_reached(product, done)
        if not any(t.exclusive_with for t in product.tasks):
            assert set(done) == set(product.ids)


@pytest.mark.parametrize("scenario,selective", [("control_box", False), ("control_box", True), ("hdd", False),
                                                 ("toybox", False)])
def test_archive_feasible_and_mutually_nondominated(scenario: str, selective: bool) -> None:
    product = load(scenario).product
    front = solve(product, {"seed": 1, "selective": selective})
    assert front.members
    for mem in front.members:
        _check_plan_against_product(product, mem.sequence, selective)
        assert front.model.objectives([(front.model.ids.index(t), w) for t, w in mem.sequence]) == pytest.approx(
            mem.objectives)
    mins = [(-m.profit, m.cost, m.time) for m in front.members]
    for a, b in itertools.permutations(mins, 2):
        assert not dominates(a, b)
    assert len(set(mins)) == len(mins)


def test_decoder_repairs_any_wolf() -> None:
    product = load("control_box").product
    rng = np.random.default_rng(7)
    for selective in (False, True):
        m = build(product, selective=selective)
        for _ in range(300):
            w = decode(m, rng.permutation(m.m), rng.integers(0, 2, m.m), rng.integers(0, 2, m.m))
            _check_plan_against_product(product, [(m.ids[j], wk) for j, wk in w.plan], selective)
            # Four vectors consistent with the plan (Fig. 2, Eq. 11, 14).
            executed = [j for j, _ in w.plan]
            assert list(w.sequence[:len(executed)]) == executed
            assert sorted(w.sequence) == list(range(m.m))
            for j in range(m.m):
                assert w.execution[j] == (j in executed)
                assert w.operator[j] + (w.execution[j] and w.robot[j]) == w.execution[j]


def test_same_seed_same_front_and_seed_matters() -> None:
    product = load("control_box").product
    a = solve(product, {"seed": 5, "selective": True})
    b = solve(product, {"seed": 5, "selective": True})
    assert [m.to_json() for m in a.members] == [m.to_json() for m in b.members]
    wolves = [optimise(build(product, selective=True), Budget(population=6, iterations=3), seed=s) for s in range(4)]
    assert len({tuple(w.plan for w in ws) for ws in wolves}) > 1


def test_pick_rules() -> None:
    objs = [(100.0, 50.0, 40.0), (80.0, 30.0, 30.0), (10.0, 5.0, 5.0)]
    assert pick(objs, 2) == (2, "index")
    assert pick(objs, prefer="profit=1") == (0, "prefer")
    assert pick(objs, prefer={"cost": 1.0, "time": 1.0}) == (2, "prefer")
    # 002 Sec. IV: the expert's benefit-cost trade-off f1 / f2 (2.0, 2.67, 2.0); the knee is still available.
    assert pick(objs) == (1, "expert")
    assert pick(objs, "balanced") == (1, "balanced")
    assert pick([(10.0, 5.0, 9.0), (20.0, 10.0, 4.0)]) == (1, "expert")  # equal ratios: the shorter time
    assert pick(objs, "2") == (2, "index")
    plans = [(("1", "robot"),), (("1", "human"), ("2", "robot")), (("3", "human"),)]
    assert pick(objs, "1h-2R", plans=plans) == (1, "plan")
    with pytest.raises(PickError, match="not on this front"):
        pick(objs, "1R-2R", plans=plans)
    with pytest.raises(PickError, match="task id then R or H"):
        pick(objs, "1X", plans=plans)
    with pytest.raises(PickError, match="out of range"):
        pick(objs, 3)
    for bad in ("profit", "speed=1", "cost=-1", "cost=0"):
        with pytest.raises(PickError):
            parse_prefer(bad)


def test_picked_plan_round_trips_and_executes(tmp_path) -> None:
    product = load("control_box").product
    front = solve(product, {"seed": 0, "selective": True})
    # The most profitable plan: with control_box's values it recovers every part its alternatives allow, so
    # plan_file reads it without --allow-partial (a selective plan that leaves a part is refused there).
    k, rule = pick([m.objectives for m in front.members], prefer="profit=1")
    m = front.members[k]
    data = plan_file.to_json(m.sequence, scenario="control_box", planner="mohgwo-v1", seed=0,
                             budget=front.budget_json(), pick={"rule": rule, "index": k}, excluded=m.excluded,
                             objectives={"profit": m.profit, "cost": m.cost, "time": m.time}, vectors=m.vectors)
    path = plan_file.write(tmp_path / "plan.json", data)
    back = plan_file.read(path, product)
    assert back.sequence == m.sequence
    assert json.loads(path.read_text())["objectives"]["profit"] == m.profit
    executed = restrict(product, back.tasks)
    follower = FixedPlanPlanner()
    follower.reset(executed, {"plan": str(path)})
    res = evaluate(executed, follower, record_latency=False)
    assert res.finished and not res.violations
    assert [(a["task"], a["worker"]) for a in res.assignments] == list(m.sequence)
    # On the whole product the leftovers are exactly what the plan excludes.
    follower = FixedPlanPlanner()
    follower.reset(product, {"plan": data})
    res = evaluate(product, follower, record_latency=False)
    assert {a["task"] for a in res.assignments} | follower.excluded_tasks() == set(product.ids)
    assert follower.excluded_tasks() == set(m.excluded)


def test_plan_file_errors_are_one_line(tmp_path) -> None:
    product = load("control_box").product
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"sequence": [{"task": "99", "worker": "robot"}]}))
    with pytest.raises(plan_file.PlanError, match=r"bad.json: sequence\[0\].task: unknown task id '99'"):
        plan_file.read(bad, product)
    with pytest.raises(plan_file.PlanError, match="sequence\\[0\\].worker"):
        plan_file.read({"sequence": [{"task": "1", "worker": "dog"}]}, product)
    with pytest.raises(plan_file.PlanError, match=r"sequence\[2\].task: task '3' is exclusive with '2'"):
        plan_file.read({"sequence": [{"task": "1", "worker": "robot"}, {"task": "2", "worker": "human"},
                                     {"task": "3", "worker": "human"}]}, product)
    with pytest.raises(plan_file.PlanError, match="before its predecessor 1"):
        plan_file.read({"sequence": [{"task": "2", "worker": "human"}]}, product)
    hdd = load("hdd").product
    with pytest.raises(plan_file.PlanError, match="hazardous"):
        plan_file.read({"sequence": [{"task": "1", "worker": "robot"}, {"task": "2", "worker": "human"}]}, hdd)
    with pytest.raises(plan_file.PlanError, match="not 'hdd'"):
        plan_file.read({"scenario": "control_box", "sequence": [{"task": "1", "worker": "robot"}]}, hdd)


def test_pick_config_selects_member() -> None:
    product = load("control_box").product
    a = MohgwoPlanner()
    a.reset(product, {"seed": 2, "selective": True, "prefer": "profit=1"})
    assert a.front.members[a.chosen].profit == max(m.profit for m in a.front.members)
    b = MohgwoPlanner()
    b.reset(product, {"seed": 2, "selective": True, "pick": 0})
    assert b.plan == list(b.front.members[0].sequence)


@pytest.mark.parametrize("planner_cls", [MohgwoPlanner, FixedPlanPlanner])
@pytest.mark.parametrize("scenario", shipped_names())
def test_round_loop_reaches_the_goal(planner_cls, scenario: str) -> None:
    """The conformance notion of 'finishes' for AND/OR products: done | excluded_tasks() is every task."""
    product = load(scenario).product
    config = {"seed": 0}
    if hasattr(planner_cls, "conformance_config"):
        config.update(planner_cls.conformance_config(product, 0))
    planner = planner_cls()
    planner.reset(product, config)
    res = evaluate(product, planner, record_latency=False)
    done = [a["task"] for a in res.assignments if a["outcome"] == "done"]
    excluded = planner.excluded_tasks()
    assert len(done) == len(set(done))
    assert set(done) | excluded == set(product.ids) and not set(done) & excluded
    assert goal_reached(product, done)
    kinds = {v.kind for v in res.violations}
    assert not (RULE_KINDS | {"worker_busy", "not_in_pool", "sequential"}) & kinds
    assert res.finished and res.end_reason == "finished"
    if not any(t.exclusive_with for t in product.tasks):
        assert not excluded


@pytest.mark.parametrize("planner_cls", [MohgwoPlanner, FixedPlanPlanner])
def test_failure_triggers_reoptimisation(planner_cls) -> None:
    base = load("control_box").product
    first = MohgwoPlanner()
    first.reset(base, {"seed": 0})
    robot_task = next(t for t, w in first.plan if w == "robot")
    tasks = tuple(replace(t, chance_of_failure=(1.0, 1.0)) if t.id == robot_task else t for t in base.tasks)
    product = Product(base.name, tasks, base.cell)
    planner = planner_cls()
    planner.reset(product, {"seed": 0, "plan": FixedPlanPlanner.conformance_config(product, 0)["plan"]})
    res = evaluate(product, planner, failures=True, record_latency=False)
    outcomes = [(a["task"], a["worker"], a["outcome"]) for a in res.assignments]
    assert (robot_task, "robot", "failed") in outcomes
    assert (robot_task, "human", "done") in outcomes       # the re-plan keeps the robot off it
    assert planner.replans >= 1
    done = {a["task"] for a in res.assignments if a["outcome"] == "done"}
    assert goal_reached(product, done)
    assert done | planner.excluded_tasks() == set(product.ids) and not done & planner.excluded_tasks()
