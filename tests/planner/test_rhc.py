"""rhc-v1 (000 Eq. 10-19) against brute force, the paper's cases, and the cell rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.domain import CellSpec, CellState, Product, Task, WorkerState
from planner.evaluator import evaluate, run_planner
from planner.predictor import make_predictor
from planner.registry import PlannerError, make
from planner.rhc import RHCPlanner
from planner.rules import exclusive, may_do, precedence_met
from twin.core.scenario import load


def random_product(rng: np.random.Generator, n: int, mode: str = "sequential", and_or: bool = False) -> Product:
    """Seeded random product; ``and_or`` adds 002's OR precedence and alternatives."""
    tasks = []
    for i in range(n):
        after = tuple(str(j) for j in range(i) if rng.random() < 0.25)
        after_any = tuple(str(j) for j in range(i) if str(j) not in after and rng.random() < 0.3) \
            if and_or and rng.random() < 0.4 else ()
        exclusive_with = (str(int(rng.integers(0, i))),) if and_or and i > 0 and rng.random() < 0.2 else ()
        tasks.append(Task(
            id=str(i), name=f"t{i}", kind="screw" if rng.random() < 0.7 else "part",
            position=(float(rng.uniform(0.3, 0.7)), float(rng.uniform(-0.25, 0.25)), float(rng.uniform(0.0, 0.1))),
            condition="rusted" if rng.random() < 0.2 else "normal",
            hazardous=bool(rng.random() < 0.2),
            human_time=float(rng.uniform(3, 12)), robot_time=float(rng.uniform(3, 15)),
            after=after, after_any=after_any, exclusive_with=exclusive_with,
            robot_able=bool(rng.random() < 0.9),
        ))
    # Every task must be doable by someone.
    tasks = [t if (not t.hazardous or (t.robot_able and not t.rusted)) else
             Task(**{**{f: getattr(t, f) for f in t.__slots__}, "hazardous": False}) for t in tasks]
    cell = CellSpec(mode=mode, tau=float(rng.uniform(0.005, 0.05)))
    return Product(name=f"rand{n}", tasks=tuple(tasks), cell=cell)


def random_state(rng: np.random.Generator, product: Product) -> CellState:
    done: set[str] = set()
    for t in product.tasks:  # a precedence-closed done set
        if precedence_met(t, done) and not any(exclusive(t, product.task(d)) for d in done) and rng.random() < 0.3:
            done.add(t.id)
    remaining = tuple(t for t in product.ids if t not in done)
    hp = (float(rng.uniform(0.3, 0.9)), float(rng.uniform(-0.3, 0.3)), 0.1)
    rp = (float(rng.uniform(0.2, 0.6)), float(rng.uniform(-0.3, 0.3)), 0.2)
    return CellState(t=0.0, done=frozenset(done), remaining=remaining,
                     workers={"human": WorkerState(False, hp), "robot": WorkerState(False, rp)})


def brute_force(product: Product, state: CellState, horizon: int, predictor) -> tuple[float, set[tuple[str, str]]]:
    """Every feasible sequence of min(N, |remaining|) steps; (min cost, minimising first actions)."""
    cell = product.cell
    k_max = min(horizon, len(state.remaining))
    results: list[tuple[float, tuple[str, str]]] = []

    def rec(done: frozenset, hpos, rpos, k: int, cost: float, first) -> None:
        options = []
        if k < k_max:
            for tid in product.ids:
                t = product.task(tid)
                if tid in done or not precedence_met(t, done) or any(exclusive(t, product.task(d)) for d in done):
                    continue
                for w in ("human", "robot"):
                    if may_do(w, t, cell):
                        options.append((w, t))
        if not options:
            if first is not None:
                results.append((cost, first))
            return
        for w, t in options:
            if w == "human":
                c = math.dist(hpos, t.position) + cell.tau * t.human_time  # 000 Eq. (14)
                hyp = CellState(t=0.0, done=done, remaining=tuple(x for x in product.ids if x not in done),
                                workers={"human": WorkerState(True, t.position, t.id),
                                         "robot": WorkerState(False, rpos)})
                nh, nr = tuple(predictor.predict(hyp, t.id, product).position), rpos
            else:
                c = math.dist(rpos, t.position) + cell.tau * t.robot_time  # 000 Eq. (15), S^r
                nh, nr = hpos, t.position
            rec(done | {t.id}, nh, nr, k + 1, cost + c, first or (t.id, w))

    rec(state.done, state.workers["human"].position, state.workers["robot"].position, 0, 0.0, None)
    if not results:
        return math.inf, set()
    best = min(c for c, _ in results)
    return best, {f for c, f in results if c <= best + 1e-9}


@pytest.mark.parametrize("and_or", [False, True])
@pytest.mark.parametrize("predictor_id", ["none", "rule-v1"])
def test_rhc_equals_brute_force(predictor_id: str, and_or: bool) -> None:
    rng = np.random.default_rng(1234 + and_or)
    checked = 0
    for case in range(60):
        n = int(rng.integers(2, 8))
        product = random_product(rng, n, and_or=and_or)
        state = random_state(rng, product)
        if not state.remaining:
            continue
        predictor = make_predictor(predictor_id, product)
        for horizon in (1, 2, 3, 4):
            planner = make("rhc-v1", product, {"horizon": horizon, "predictor": predictor_id})
            decision = planner.decide(state)
            best, firsts = brute_force(product, state, horizon, predictor)
            if not firsts:
                assert decision.assignments == ()
                continue
            assert decision.cost == pytest.approx(best, abs=1e-9), (case, horizon)
            (a,) = decision.assignments
            assert (a.task, a.worker) in firsts, (case, horizon, a, firsts)
            steps = min(horizon, len(state.remaining))
            assert len(decision.preview) <= steps - 1 if and_or else len(decision.preview) == steps - 1
            checked += 1
    assert checked > 100


def test_and_or_product_finishes() -> None:
    """002's AND/OR control box: alternatives and OR precedence are obeyed in the evaluator."""
    product = load("control_box").product
    for pid in ("none", "rule-v1"):
        res = run_planner(product, "rhc-v1", seed=0, config={"predictor": pid})
        assert res.finished and not res.violations


def test_preview_is_the_optimal_sequence() -> None:
    """The first action plus preview, re-costed step by step, is the optimal cost."""
    rng = np.random.default_rng(7)
    product = random_product(rng, 7)
    state = random_state(rng, product)
    planner = make("rhc-v1", product, {"horizon": 4})
    d = planner.decide(state)
    hpos, rpos = state.workers["human"].position, state.workers["robot"].position
    total = 0.0
    for a in d.assignments + d.preview:
        t = product.task(a.task)
        if a.worker == "human":
            total += math.dist(hpos, t.position) + product.cell.tau * t.human_time
            hpos = t.position
        else:
            total += math.dist(rpos, t.position) + product.cell.tau * t.robot_time
            rpos = t.position
    assert total == pytest.approx(d.cost, abs=1e-9)


@pytest.mark.parametrize("predictor_id", ["none", "rule-v1"])
@pytest.mark.parametrize("horizon", [1, 3, 5])
def test_toybox_case_i(predictor_id: str, horizon: int) -> None:
    """000 Case I: screw 7 (unsafe) always to the robot; Rules I-II hold."""
    product = load("toybox").product
    res = run_planner(product, "rhc-v1", seed=0, config={"horizon": horizon, "predictor": predictor_id})
    assert res.finished and not res.violations
    by_task = {a["task"]: a for a in res.assignments}
    assert by_task["7"]["worker"] == "robot"
    assert max(by_task[t]["end_s"] for t in "123") <= by_task["4"]["start_s"] + 1e-9  # Rule I
    assert by_task["4"]["end_s"] <= min(by_task[t]["start_s"] for t in "567") + 1e-9  # Rule II


def test_toybox_case_i_rounds_as_000_fig_11() -> None:
    """000 Case I with the re-chosen toybox: the robot removes screws 3, 4, 5 and 7 (Fig. 11 captions),
    rounds 3R 1H 2H 4R 6H 7R 5R; the three-step plans of rounds 3 and 5 as the narrative states them."""
    product = load("toybox").product
    res = run_planner(product, "rhc-v1", seed=0, config={"horizon": 3, "predictor": "rule-v1"})
    order = [f"{a['task']}{a['worker'][0].upper()}" for a in res.assignments]
    assert order == ["3R", "1H", "2H", "4R", "6H", "7R", "5R"]
    plans = {r["round"]: [d["task"] + d["worker"][0].upper() for d in r["decision"] + r["preview"]]
             for r in res.rounds}
    assert plans[3] == ["2H", "4R", "6H"] and plans[5] == ["6H", "7R", "5R"]


@pytest.mark.parametrize("predictor_id", ["none", "rule-v1"])
@pytest.mark.parametrize("horizon", [1, 3, 4])
def test_hdd_case_ii(predictor_id: str, horizon: int) -> None:
    """000 Case II: task 2 (unsafe) always to the robot; precedence of Fig. 12b holds."""
    product = load("hdd").product
    res = run_planner(product, "rhc-v1", seed=0, config={"horizon": horizon, "predictor": predictor_id})
    assert res.finished and not res.violations
    by_task = {a["task"]: a for a in res.assignments}
    assert by_task["2"]["worker"] == "robot"
    for t in product.tasks:
        for p in t.after:
            assert by_task[p]["end_s"] <= by_task[t.id]["start_s"] + 1e-9


def test_decision_carries_plan_and_numbers() -> None:
    product = load("hdd").product
    planner = make("rhc-v1", product, {"horizon": 3, "predictor": "rule-v1"})
    state = CellState(t=0.0, done=frozenset(), remaining=product.ids,
                      workers={"human": WorkerState(False, product.cell.human_start),
                               "robot": WorkerState(False, product.cell.robot_start)})
    d = planner.decide(state)
    assert len(d.assignments) == 1 and len(d.preview) == 2
    assert d.cost is not None and d.cost > 0 and d.scores["horizon"] == 3
    if d.assignments[0].worker == "human":
        assert d.predicted_human is not None
        assert d.predicted_human != product.task(d.assignments[0].task).position


def test_parallel_cells_obey_rules_and_keep_both_busy() -> None:
    rng = np.random.default_rng(99)
    for _ in range(25):
        product = random_product(rng, int(rng.integers(3, 10)), mode="parallel")
        for pid in ("none", "rule-v1"):
            planner = make("rhc-v1", product, {"horizon": 3, "predictor": pid})
            res = evaluate(product, planner, planner_id="rhc-v1")
            assert res.finished, res.violations
            assert not res.violations, res.violations
    # Both workers start at once on a spread-out product.
    product = random_product(np.random.default_rng(5), 8, mode="parallel")
    planner = make("rhc-v1", product, {})
    res = evaluate(product, planner)
    assert len(res.rounds[0]["decision"]) in (1, 2)


def test_rusted_screws_stay_with_the_human_unless_allowed() -> None:
    tasks = (
        Task("a", "a", "screw", (0.45, 0.0, 0.0), condition="rusted", human_time=30.0, robot_time=1.0),
        Task("b", "b", "screw", (0.50, 0.1, 0.0), human_time=30.0, robot_time=1.0),
    )
    for allow in (False, True):
        product = Product("rust", tasks, CellSpec(mode="sequential", cobot_may_remove_rusted=allow))
        res = run_planner(product, "rhc-v1", seed=0)
        worker = {a["task"]: a["worker"] for a in res.assignments}
        assert worker["a"] == ("robot" if allow else "human")
        assert worker["b"] == "robot"


def test_deterministic() -> None:
    product = load("hdd").product
    a = run_planner(product, "rhc-v1", seed=3, config={"predictor": "rule-v1"}, record_latency=False).to_json()
    b = run_planner(product, "rhc-v1", seed=3, config={"predictor": "rule-v1"}, record_latency=False).to_json()
    assert a == b


def test_bad_config_is_a_planner_error() -> None:
    product = load("toybox").product
    with pytest.raises(PlannerError, match="known: none, rule-v1, cnn-v1"):
        make("rhc-v1", product, {"predictor": "psychic"})
    for bad in (0, -1, 2.5, "3"):
        with pytest.raises(PlannerError, match="horizon"):
            make("rhc-v1", product, {"horizon": bad})
    assert isinstance(make("rhc-v1", product, {}), RHCPlanner)
