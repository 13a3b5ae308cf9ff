"""stackelberg-v1 and nongame-v1 (001 Sec. 3, Eq. 2-11, 21-24)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.domain import CellSpec, CellState, Product, Task, WorkerState
from planner.evaluator import evaluate, run_planner
from planner.stackelberg import (
    COBOT_STATE,
    HUMAN_STATE,
    Action,
    NonGamePlanner,
    StackelbergPlanner,
    build_game,
    nongame,
    stackelberg,
)
from twin.core.scenario import load

W_EQUAL = {"w_h": [0.25, 0.25, 0.25, 0.25], "w_c": [0.5, 0.3, 0.2]}


def _three_screws(mode: str = "parallel") -> Product:
    """Human at (0.8, 0), cobot at (0.2, 0), all at z = 0; S3 is rusted."""
    cell = CellSpec(human_start=(0.8, 0.0, 0.0), robot_start=(0.2, 0.0, 0.0), mode=mode)  # type: ignore[arg-type]
    tasks = (
        Task("S1", "S1", "screw", (0.7, 0.0, 0.0)),
        Task("S2", "S2", "screw", (0.4, 0.0, 0.0)),
        Task("S3", "S3", "screw", (0.7, 0.2, 0.0), condition="rusted", human_time=8.0),
    )
    return Product("three", tasks, cell)


def _start_state(product: Product) -> CellState:
    c = product.cell
    return CellState(t=0.0, done=frozenset(), remaining=product.ids,
                     workers={"human": WorkerState(False, c.human_start), "robot": WorkerState(False, c.robot_start)})


def _index(actions, label: str) -> int:
    for i, a in enumerate(actions):
        if (a.task or a.kind) == label:
            return i
    raise KeyError(label)


def test_utilities_match_hand_computed_values() -> None:
    product = _three_screws()
    p = StackelbergPlanner()
    p.reset(product, {"weights": W_EQUAL})
    g = p.game(_start_state(product))
    assert [a.task or a.kind for a in g.human] == ["S1", "S2", "S3", "standby"]
    assert [a.task or a.kind for a in g.cobot] == ["S1", "S2", "standby"]  # rusted S3 is not the cobot's
    h, c = (lambda k: _index(g.human, k)), (lambda k: _index(g.cobot, k))
    # Distances by hand: max D_hc is human standby (0.8, 0) vs cobot standby (0.2, 0) = 0.6, min is 0 (S1, S1).
    # Human travel: S1 0.1, S2 0.4, S3 sqrt(0.05), standby 0 -> Eq. (5) divides by 0.4.
    # Cobot travel: S1 0.5, S2 0.2, standby 0 -> Eq. (10) divides by 0.5.
    u_h_s3_s2 = 0.25 * (math.sqrt(0.13) / 0.6) + 0.25 * (-math.sqrt(0.05) / 0.4) + 0.25 * 1 + 0.25 * 0
    u_c_s3_s2 = 0.5 * (math.sqrt(0.13) / 0.6) + 0.3 * (-0.2 / 0.5) + 0.2 * 1
    # Human on normal S1 while the cobot stands by: penalty 1 = -1, penalty 2 = U_c-state(sta->sta) = -1.
    u_h_s1_sb = 0.25 * (0.5 / 0.6) + 0.25 * (-0.1 / 0.4) + 0.25 * 1 + 0.25 * (0.5 * -1 + 0.5 * -1)
    u_c_s1_sb = 0.5 * (0.5 / 0.6) + 0.3 * 0 + 0.2 * -1
    # Human standby while the cobot goes to S2: state sta->sta = -1, no penalty.
    u_h_sb_s2 = 0.25 * (0.4 / 0.6) + 0.25 * 0 + 0.25 * -1 + 0.25 * 0
    assert g.u_h[h("S3"), c("S2")] == pytest.approx(u_h_s3_s2, abs=1e-12)
    assert g.u_c[h("S3"), c("S2")] == pytest.approx(u_c_s3_s2, abs=1e-12)
    assert g.u_h[h("S1"), c("standby")] == pytest.approx(u_h_s1_sb, abs=1e-12)
    assert g.u_c[h("S1"), c("standby")] == pytest.approx(u_c_s1_sb, abs=1e-12)
    assert g.u_h[h("standby"), c("S2")] == pytest.approx(u_h_sb_s2, abs=1e-12)
    # Eq. (21): the non-game human utility drops the penalties.
    assert g.u_h_nongame[h("S1"), c("standby")] == pytest.approx(u_h_s1_sb - 0.25 * -1, abs=1e-12)
    # Constraint 1: rusted S3 needs SR2 = 0.25 m; the cobot at S1 would be 0.2 m away.
    assert not g.admissible[h("S3"), c("S1")]
    assert g.admissible[h("S2"), c("S1")]          # 0.3 m > SR1
    assert not g.admissible[h("S1"), c("S1")]      # one task, one worker
    assert g.admissible[h("S1"), c("standby")]     # an idle member is always admissible


def test_state_tables_are_the_papers() -> None:
    # 001 Table 3 / Table 4 spot checks: (from, to).
    assert HUMAN_STATE[("sta", "mov")] == 1 and HUMAN_STATE[("dis", "mov")] == -1 and HUMAN_STATE[("sta", "sta")] == -1
    assert COBOT_STATE[("rep", "mov")] == -0.5 and COBOT_STATE[("rep", "rep")] == 0.5
    assert COBOT_STATE[("dis", "end")] == -1


def _random_game(rng: np.random.Generator, n_h: int, n_c: int, sequential: bool = False):
    cell = CellSpec()

    def acts(n: int, table, who: str) -> list[Action]:
        out = []
        for k in range(n):
            pos = tuple(float(v) for v in rng.uniform(0, 0.6, 3))
            out.append(Action("task", f"{who}{k}" if rng.random() < 0.7 else f"T{k}", pos,  # type: ignore[arg-type]
                              float(rng.uniform(0, 0.5)), table[("sta", "mov")], bool(rng.random() < 0.4)))
        out.append(Action("standby", None, (0.3, 0.0, 0.0), 0.0, table[("sta", "sta")]))
        return out

    w_h = rng.dirichlet(np.ones(4))
    w_c = rng.dirichlet(np.ones(3))
    return build_game(acts(n_h, HUMAN_STATE, "h"), acts(n_c, COBOT_STATE, "c"), w_h, w_c, cell,
                      sequential=sequential)


@pytest.mark.parametrize("sequential", [False, True])
def test_equilibrium_satisfies_eq2_eq3_exhaustively(sequential: bool) -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        g = _random_game(rng, int(rng.integers(1, 5)), int(rng.integers(1, 5)), sequential)
        i_star, j_star, _ = stackelberg(g)
        assert g.admissible[i_star, j_star]
        # Brute-force follower best responses j'_i, then Eq. (2) over every i and Eq. (3) over every j.
        best = {}
        for i in range(len(g.human)):
            js = [j for j in range(len(g.cobot)) if g.admissible[i, j]]
            if js:
                best[i] = max(js, key=lambda j: g.u_c[i, j])
        for i, j in best.items():
            assert g.u_h[i_star, j_star] >= g.u_h[i, j] - 1e-12                       # Eq. (2)
        for j in range(len(g.cobot)):
            if g.admissible[i_star, j]:
                assert g.u_c[i_star, j_star] >= g.u_c[i_star, j] - 1e-12              # Eq. (3)


def test_nongame_is_each_sides_own_argmax() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        g = _random_game(rng, int(rng.integers(1, 5)), int(rng.integers(1, 5)))
        k, l_ = nongame(g)
        uh = np.where(g.admissible, g.u_h_nongame, -np.inf)
        assert uh[k].max() == uh.max()                                        # Eq. (23)
        uc = np.where(g.admissible, g.u_c, -np.inf)
        if g.human[k].kind == "task":
            uc[:, [j for j, a in enumerate(g.cobot) if a.task == g.human[k].task]] = -np.inf
            uc[:, g.exclusive[k]] = -np.inf
        if np.isfinite(uc).any():
            assert uc[:, l_].max() == uc.max()                                # Eq. (24)
        if g.human[k].kind == "task" and g.cobot[l_].kind == "task":
            assert g.human[k].task != g.cobot[l_].task


def test_table7_cases_stackelberg_is_safe_and_matches_the_paper_where_it_should() -> None:
    seqs = {}
    for k in (1, 2, 3, 4):
        p = load(f"stackelberg_case{k}").product
        st = run_planner(p, "stackelberg-v1")
        ng = run_planner(p, "nongame-v1")
        assert st.finished and not st.violations, (k, st.violations)
        seqs[k] = (st, ng)

    def order(r) -> list[str]:
        return [f"{a['task']}{a['worker'][0]}" for a in sorted(r.assignments, key=lambda a: a["start_s"])]

    # 001 Table 7 sequences of the Stackelberg approach.
    assert order(seqs[1][0]) == ["S2h", "S3r", "S4r", "S1h"]
    assert order(seqs[2][0]) == ["S1h", "S4r", "S3h", "S2r"]
    assert order(seqs[3][0]) == ["S3h", "S2r", "S1h"]
    assert set(order(seqs[4][0])) == {"S2r", "S3h", "S1r"}
    # Case 3: the non-game human takes everything and is slower (Table 7: 28.4 s vs 18.6 s).
    assert order(seqs[3][1]) == ["S2h", "S3h", "S1h"]
    assert seqs[3][1].makespan_s > seqs[3][0].makespan_s
    # Case 4: the non-game human walks into the cobot's safety range at S2 (Table 7: task fails).
    assert any(v.kind == "separation" for v in seqs[4][1].violations)


def test_sequential_cell_gets_one_assignment_per_round() -> None:
    product = _three_screws("sequential")
    for cls in (StackelbergPlanner, NonGamePlanner):
        p = cls()
        p.reset(product, {"weights": W_EQUAL})
        res = evaluate(product, p, record_latency=False)
        assert res.finished and not res.violations
        assert all(len(r["decision"]) == 1 for r in res.rounds)


def test_give_up_stalls_only_when_allowed() -> None:
    product = load("cover16").product
    lazy = {"w_h": [0.0, 1.0, 0.0, 0.0], "w_c": [0.0, 1.0, 0.0]}  # standby always travels least
    p = StackelbergPlanner()
    p.reset(product, {"weights": lazy, "give_up": True})
    res = evaluate(product, p, record_latency=False)
    assert not res.finished and res.end_reason == "deadlock"
    p.reset(product, {"weights": lazy})
    assert evaluate(product, p, record_latency=False).finished


def test_bad_weights_are_refused() -> None:
    p = StackelbergPlanner()
    with pytest.raises(ValueError, match="w_h"):
        p.reset(_three_screws(), {"weights": {"w_h": [0.5, 0.5, 0.5, 0.5]}})
    with pytest.raises(ValueError, match="w_c"):
        p.reset(_three_screws(), {"weights": {"w_c": [1.0, 0.0]}})


def test_working_range_keeps_the_cobot_off_out_of_range_screws() -> None:
    p = load("stackelberg_case3").product
    res = run_planner(p, "stackelberg-v1")
    robot_tasks = {a["task"] for a in res.assignments if a["worker"] == "robot"}
    assert robot_tasks == {"S2"}


def test_reused_planner_with_its_geometry_cache_equals_fresh_planners() -> None:
    product = load("cover16").product
    rng = np.random.default_rng(11)
    reused = StackelbergPlanner()
    for _ in range(8):
        w = {"w_h": list(rng.dirichlet(np.ones(4))), "w_c": list(rng.dirichlet(np.ones(3)))}
        fresh = StackelbergPlanner()
        fresh.reset(product, {"weights": w, "give_up": True})
        reused.reset(product, {"weights": w, "give_up": True})
        a = evaluate(product, fresh, record_latency=False)
        b = evaluate(product, reused, record_latency=False)
        assert a.assignments == b.assignments and a.safety_index == b.safety_index
    assert len(reused._cache) > len(fresh._cache)


def test_fast_solver_equals_the_full_game() -> None:
    from planner.stackelberg import build_geometry

    rng = np.random.default_rng(9)
    for _ in range(200):
        g = _random_game(rng, int(rng.integers(1, 6)), int(rng.integers(1, 6)))
        geo = build_geometry(g.human, g.cobot, CellSpec())
        w_h, w_c = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(3))
        for allow_idle in (True, False):
            full = geo.game(w_h, w_c, allow_idle=allow_idle)
            i, j, _ = stackelberg(full)
            fi, fj, uh, uc = geo.solve(w_h, w_c, allow_idle=allow_idle)
            assert (fi, fj) == (i, j)
            assert uh == full.u_h[i, j] and uc == full.u_c[i, j]
