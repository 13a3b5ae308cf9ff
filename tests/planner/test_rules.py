"""The rule book (planner/rules.py): one hand-made case per rule, each with its paper citation, and the
rules every registered planner must keep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import rules
from planner.base import NotApplicable
from planner.domain import Assignment, CellSpec, CellState, Failure, Product, Task, WorkerState
from planner.evaluator import evaluate
from planner.registry import available_planners, load_class
from planner.rules import Violation, ViolationKind

K = ViolationKind
CELL = CellSpec(human_start=(0.85, 0.0, 0.1), robot_start=(0.3, -0.25, 0.3))


def _screw(tid: str, x: float, y: float, **kw) -> Task:
    return Task(tid, tid, kw.pop("kind", "screw"), (x, y, 0.0), **kw)


def _state(product: Product, *, done=(), busy: dict[str, str] | None = None, t: float = 1.0,
           blocked=frozenset()) -> CellState:
    busy = busy or {}
    in_progress = tuple(busy.values())
    remaining = tuple(tid for tid in product.ids if tid not in done and tid not in in_progress)
    workers = {}
    for w, start in (("human", product.cell.human_start), ("robot", product.cell.robot_start)):
        tid = busy.get(w)
        workers[w] = WorkerState(busy=tid is not None, position=product.task(tid).position if tid else start, task=tid,
                                 free_at=t + 5.0 if tid else 0.0)
    return CellState(t=t, done=frozenset(done), remaining=remaining, workers=workers, in_progress=in_progress,
                     blocked=frozenset(blocked))


PRODUCT = Product("rules", (
    _screw("a", 0.45, 0.00),
    _screw("b", 0.45, 0.10, after=("a",)),                         # AND precedence
    _screw("c", 0.55, -0.20, after_any=("a", "d")),                # OR precedence
    _screw("d", 0.60, 0.20),
    _screw("x", 0.35, 0.25, exclusive_with=("y",)),                # AND/OR alternatives
    _screw("y", 0.35, -0.25),
    _screw("hz", 0.50, -0.10, kind="part", hazardous=True),
    _screw("ru", 0.62, 0.05, condition="rusted"),
    _screw("na", 0.40, 0.18, robot_able=False),
    _screw("far", 0.80, 0.30),                                     # 0.85 m from the base
), CellSpec(human_start=(0.85, 0.0, 0.1), robot_start=(0.3, -0.25, 0.3), working_range=(0.0, 0.80)))


# (case, worker, task, state kwargs, expected kind, citation)
CASES = [
    ("free task", "human", "a", {}, None, "-"),
    ("AND predecessor not done", "robot", "b", {}, K.PRECEDENCE, "000 Eq. (7)"),
    ("AND predecessor done", "robot", "b", {"done": ("a",)}, None, "000 Eq. (7)"),
    ("no OR predecessor done", "robot", "c", {}, K.PRECEDENCE, "002 Eq. (9)"),
    ("one OR predecessor done", "robot", "c", {"done": ("d",)}, None, "002 Eq. (9)"),
    ("alternative done", "robot", "y", {"done": ("x",)}, K.ALTERNATIVE, "002 Eq. (16)"),
    ("alternative under way", "robot", "y", {"busy": {"human": "x"}}, K.ALTERNATIVE, "002 Eq. (16)"),
    ("hazardous task to the human", "human", "hz", {}, K.HAZARDOUS_TO_HUMAN, "000 Eq. (6)"),
    ("hazardous task to the robot", "robot", "hz", {}, None, "000 Eq. (6)"),
    ("rusted screw to the cobot", "robot", "ru", {}, K.RUSTED_TO_ROBOT, "001 Sec. 3.1.1"),
    ("rusted screw to the human", "human", "ru", {}, None, "001 Sec. 3.1.1"),
    ("task the cobot is not able to do", "robot", "na", {}, K.ABILITY, "robot_able"),
    ("outside the cobot's working range", "robot", "far", {}, K.OUT_OF_RANGE, "001 Sec. 3.1, Fig. 1"),
    ("outside the working range, to the human", "human", "far", {}, None, "001 Sec. 3.1"),
    ("worker busy", "human", "d", {"busy": {"human": "a"}}, K.WORKER_BUSY, "-"),
    ("task done", "robot", "a", {"done": ("a",)}, K.NOT_IN_POOL, "-"),
    ("task under way", "robot", "a", {"busy": {"human": "a"}}, K.NOT_IN_POOL, "-"),
    ("blocked pairing", "robot", "a", {"blocked": {("a", "robot")}}, K.BLOCKED, "failure cap"),
]


@pytest.mark.parametrize("case,worker,task,kw,kind,cite", CASES, ids=[c[0] for c in CASES])
def test_admission_table(case, worker, task, kw, kind, cite) -> None:
    state = _state(PRODUCT, **kw)
    v = rules.admission(PRODUCT, state, worker, task, blocked=state.blocked)
    assert (v.kind if v else None) == kind, (case, cite, v)
    if v is not None:
        assert v.task == task and v.worker == worker and v.t == state.t


def test_both_alternatives_in_one_decision_and_sequential_cut() -> None:
    ok, bad = rules.admit(PRODUCT, _state(PRODUCT), [Assignment("x", "human"), Assignment("y", "robot")])
    assert [a.task for a in ok] == ["x"] and [v.kind for v in bad] == [K.ALTERNATIVE]       # 002 Eq. (16)
    seq = Product("seq", PRODUCT.tasks, CellSpec(mode="sequential"))
    ok, bad = rules.admit(seq, _state(seq), [Assignment("a", "human"), Assignment("d", "robot")])
    assert [a.task for a in ok] == ["a"] and [(v.kind, v.task) for v in bad] == [(K.SEQUENTIAL, "d")]  # 000 Sec. II-3


def test_safety_range_is_the_humans_whichever_worker_is_admitted() -> None:
    """001 Eq. (1), Sec. 3.1.2: SR2 while the human works on or heads to a rusted screw, SR1 otherwise."""
    rusted = _screw("r", 0.45, 0.20, condition="rusted")
    normal = _screw("n", 0.45, 0.20)
    robot_task = _screw("t", 0.45, 0.0)
    assert rules.safety_range(CELL, rusted) == CELL.sr2 and rules.safety_range(CELL, normal) == CELL.sr1
    assert rules.safety_range(CELL, None) == CELL.sr1
    d = math.dist(rusted.position, robot_task.position)
    assert CELL.sr1 < d < CELL.sr2
    # A free human picking the rusted screw beside the busy robot: SR2 applies (the old copies used SR1).
    assert not rules.separated(CELL, rusted, "human", robot_task, "robot")
    # A free robot picking a task beside the human on a rusted screw: SR2 too.
    assert not rules.separated(CELL, robot_task, "robot", rusted, "human")
    assert rules.separated(CELL, normal, "human", robot_task, "robot")


def test_separation_breaches_over_a_timeline() -> None:
    """001 Sec. 3.2 constraint 1: both working closer than the range in force."""
    p = Product("sep", (_screw("r", 0.45, 0.20, condition="rusted"), _screw("t", 0.45, 0.0)), CELL)
    out = rules.separation_breaches(p, [("r", "human", 0.0, 5.0), ("t", "robot", 4.0, 6.0)])
    assert [(v.kind, v.task, v.t) for v in out] == [(K.SEPARATION, "r", 4.0)]
    assert rules.separation_breaches(p, [("r", "human", 0.0, 5.0), ("t", "robot", 5.0, 6.0)]) == []


def test_chance_of_failure_draw_order() -> None:
    """003 Sec. 4.4: p ~ U(lo, hi) first, then u ~ U(0, 1); fails when u < p; no range, no draw."""
    task = _screw("f", 0.4, 0.0, chance_of_failure=(0.2, 0.6))
    for seed in range(20):
        ref = np.random.default_rng(seed)
        p = ref.uniform(0.2, 0.6)
        fail = ref.random() < p
        assert rules.draw_failure(task, np.random.default_rng(seed)) == (bool(fail), float(p))
    rng = np.random.default_rng(1)
    assert rules.draw_failure(_screw("g", 0.4, 0.0), rng) == (False, 0.0)
    assert rng.random() == np.random.default_rng(1).random()  # nothing consumed


def test_failure_cap_blocks_the_pairing_then_the_task() -> None:
    cap = rules.FailureCap(PRODUCT, 2)
    assert cap.failed("a", "robot") == (False, False)
    assert cap.failed("a", "robot") == (True, False)       # the human may still do it
    assert cap.failed("a", "human") == (False, False)
    assert cap.failed("a", "human") == (True, True)        # nobody left: the task is given up
    assert cap.failed("hz", "robot") == (False, False)
    assert cap.failed("hz", "robot") == (True, True)       # hazardous: only the robot could
    assert rules.nothing_left(PRODUCT, ["a", "b"], [], blocked_tasks=cap.tasks)  # b depends on a


def test_violation_json_round_trip_and_counts() -> None:
    v = Violation(K.OUT_OF_RANGE, 1.25, "far", "robot", "outside")
    assert Violation.from_json(v.to_json()) == v and v.to_json()["kind"] == "out_of_range"
    assert rules.count_by_kind([v, v.to_json(), Violation(K.PRECEDENCE, 0.0)]) == {"precedence": 1, "out_of_range": 2}


# -- every registered planner ----------------------------------------------------------------------------------------

def _planner(pid: str, product: Product, seed: int = 0):
    cls = load_class(pid)
    cfg = {"seed": seed}
    if hasattr(cls, "conformance_config"):
        cfg.update(cls.conformance_config(product, seed))
    planner = cls()
    try:
        planner.reset(product, cfg)
    except NotApplicable as exc:
        pytest.skip(f"{pid}: {exc}")
    return planner


# The robot works on t; the human's rusted screw r lies 0.20 m from it (SR1 0.15 < 0.20 < SR2 0.25).
SR2_PRODUCT = Product("sr2", (
    _screw("t", 0.45, 0.00),
    _screw("r", 0.45, 0.20, condition="rusted"),
    _screw("n", 0.45, -0.30),
    _screw("k", 0.70, 0.28, condition="rusted"),
), CELL)


@pytest.mark.parametrize("planner_id", available_planners(evaluator=True))
def test_sr2_when_the_human_takes_a_rusted_screw_beside_the_busy_robot(planner_id: str) -> None:
    planner = _planner(planner_id, SR2_PRODUCT)
    state = _state(SR2_PRODUCT, busy={"robot": "t"})
    decision = planner.decide(state)
    human = [a.task for a in decision.assignments if a.worker == "human"]
    allows_separation = planner_id == "nongame-v1"  # 001 Sec. 5.1.2: constraint 1 is not imposed
    if not allows_separation:
        assert "r" not in human, (planner_id, decision)
    ok, bad = rules.admit(SR2_PRODUCT, state, decision.assignments)
    assert not bad, bad


def test_a_rusted_screw_beside_the_busy_robot_is_refused_for_every_safe_planner_over_a_run() -> None:
    """The same situation over a whole evaluated run: no separation breach judged by the rule book."""
    for pid in available_planners(evaluator=True):
        if pid == "nongame-v1":
            continue
        planner = _planner(pid, SR2_PRODUCT)
        res = evaluate(SR2_PRODUCT, planner, planner_id=pid, record_latency=False)
        assert res.finished and not res.violations, (pid, res.violations)


WR_PRODUCT = Product("wr", tuple(
    _screw(f"s{i}", x, y) for i, (x, y) in enumerate(
        [(0.30, 0.0), (0.40, 0.1), (0.50, -0.1), (0.62, 0.0), (0.66, 0.2), (0.40, -0.25), (0.68, -0.15)])),
    CellSpec(human_start=(0.85, 0.0, 0.1), robot_start=(0.3, -0.25, 0.3), working_range=(0.0, 0.6)))


@pytest.mark.parametrize("planner_id", available_planners(evaluator=True))
def test_no_planner_gives_the_robot_a_task_outside_its_working_range(planner_id: str) -> None:
    """001 Sec. 3.1 constraint 2 (Fig. 1)."""
    planner = _planner(planner_id, WR_PRODUCT)
    res = evaluate(WR_PRODUCT, planner, planner_id=planner_id, record_latency=False)
    assert res.finished, res.end_reason
    assert not [v for v in res.violations if v.kind == K.OUT_OF_RANGE]
    for a in res.assignments:
        if a["worker"] == "robot":
            assert rules.in_working_range(WR_PRODUCT.task(a["task"]), WR_PRODUCT.cell), a


@pytest.mark.parametrize("planner_id", available_planners(evaluator=True))
def test_shipped_case3_working_range(planner_id: str) -> None:
    """001 Table 5 case 3: S1 and S3 lie outside the cobot's working range; nobody sends it there."""
    from twin.core.scenario import load

    product = load("stackelberg_case3").product
    planner = _planner(planner_id, product)
    res = evaluate(product, planner, planner_id=planner_id, record_latency=False)
    assert res.finished
    robot = {a["task"] for a in res.assignments if a["worker"] == "robot"}
    assert not robot & {"S1", "S3"}, (planner_id, res.assignments)


def test_greedy_hands_a_blocked_pairing_to_the_other_worker() -> None:
    planner = _planner("greedy-v1", SR2_PRODUCT)
    state = _state(SR2_PRODUCT, blocked={("t", "robot"), ("n", "robot")})
    state = CellState(**{**{f: getattr(state, f) for f in state.__slots__},
                         "failures": (Failure("t", "robot", "seized", 0.5),)})
    decision = planner.decide(state)
    assert ("t", "robot") not in {(a.task, a.worker) for a in decision.assignments}
    assert not rules.admit(SR2_PRODUCT, state, decision.assignments, blocked=state.blocked)[1]
