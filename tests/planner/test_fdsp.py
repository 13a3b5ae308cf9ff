"""fdsp-v1 (003): matrices by hand, the inner and outer loop, the state file, real episodes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planner.domain import CellSpec, CellState, Product, Task, TaskDone, TaskFailed, WorkerState
from planner.fdsp import (
    FDSPPlanner,
    StateFileError,
    build_model,
    evolve,
    free_directions,
    load_state,
    with_chance_of_failure,
)
from twin.core.scenario import load

# A 3-part product small enough to compute by hand (directions x+, x-):
#   A moves x- sliding on B (parallel); B blocks A in x+.
#   B moves x+ unscrewing from A (thread) and pulling off C (perpendicular); A blocks B in x-.
#   C is pinned by B in both directions.
TINY = Product(
    name="tiny",
    directions=("x+", "x-"),
    tasks=(
        Task("A", "A", "part", (0.40, 0.0, 0.02), contacts={"B": {"x+": "impossible", "x-": "parallel"}}),
        Task("B", "B", "part", (0.45, 0.0, 0.02),
             contacts={"A": {"x-": "impossible", "x+": "thread"}, "C": {"x+": "perpendicular"}}),
        Task("C", "C", "part", (0.50, 0.0, 0.02), contacts={"B": {"x-": "impossible", "x+": "impossible"}}),
    ),
    cell=CellSpec(mode="sequential"),
)


def _state(product: Product, done: set[str], failures: int = 0) -> CellState:
    return CellState(
        t=0.0, done=frozenset(done), remaining=tuple(t for t in product.ids if t not in done),
        workers={"human": WorkerState(False, (0.8, 0.0, 0.1)), "robot": WorkerState(False, (0.3, 0.0, 0.3))},
    )


def _fresh(product: Product = TINY, **cfg) -> FDSPPlanner:
    p = FDSPPlanner()
    p.reset(product, {"seed": 0, "mc_samples": 1, **cfg})
    return p


def test_contact_relation_and_initial_matrices_by_hand() -> None:
    m = build_model(TINY)
    # 003 Eq. (1): row i, block j, columns (x+, x-): 1 where j blocks i ("Direct/Impossible").
    assert m.C.tolist() == [[0, 0, 1, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 1, 1, 0, 0]]
    # 003 Eq. (2): OR over directions.
    assert m.R.astype(int).tolist() == [[0, 1, 0], [1, 0, 0], [0, 1, 0]]
    # 003 Table 1, compressed over all parts.
    F, U = m.F0.sum(axis=1), m.U0.sum(axis=1)
    assert np.allclose(F, [[1.0, 0.1], [0.25, 1.0], [1.0, 1.0]])
    assert np.allclose(U, [[0.0, 0.05], [0.11, 0.0], [0.0, 0.0]])
    # Layered candidate set (003 Sec. 4.1): A and B are free at once, C only after B.
    assert [[m.ids[i] for i in layer] for layer in m.layers] == [["A", "B"], ["C"]]
    assert m.ucontact.sum() == 3  # parallel, thread, perpendicular


def test_summation_eq6_expected_and_monte_carlo() -> None:
    p = _fresh()
    present = np.ones(3, dtype=bool)
    S = p.summation(np.array([0, 1]), present, monte_carlo=False)
    # A x-: 0.1 + 0.05 + 2*0.05;  B x+: 0.25 + 0.11 + 2*sqrt(0.1^2 + 0.01^2).
    assert S[0, 1] == pytest.approx(0.25)
    assert S[1, 0] == pytest.approx(0.36 + 2 * math.sqrt(0.0101))
    mc = _fresh(mc_samples=20000).summation(np.array([0, 1]), present, monte_carlo=True)
    assert mc[0, 1] == pytest.approx(0.25, abs=0.01)
    assert mc[1, 0] == pytest.approx(S[1, 0], abs=0.01)


def test_first_decision_picks_lowest_summation_with_free_direction() -> None:
    p = _fresh()
    d = p.decide(_state(TINY, set()))
    assert [(a.task, a.worker, a.direction) for a in d.assignments] == [("A", "robot", "x-")]
    assert [a.task for a in d.preview] == ["B", "C"]
    assert d.scores["summation"] == pytest.approx(0.25)


def test_failure_penalty_confidence_and_recursion_stopper_by_hand() -> None:
    p = _fresh()
    p.decide(_state(TINY, set()))
    p.observe(TaskFailed("A", "robot", 1.0, "failed"))
    ia, ib, ic = 0, 1, 2
    xp, xm = 0, 1
    # Penalty = cost * confidence (003 Sec. 4.3): A's own entry in the tried direction ...
    assert p.P[ia, ib, xm] == pytest.approx(0.1 * 0.05)
    # ... and B, A's only contacting part, on its contact-interference entries.
    assert p.P[ib, ia, xp] == pytest.approx(0.1 * 0.1)
    assert p.P[ib, ic, xp] == pytest.approx(0.1 * 0.01)
    assert p.P.sum() == pytest.approx(0.016)
    # 003 Eq. (7): U <- U e^(0.01/U) on the same entries; certain (0) entries stay 0.
    assert p.Uu[ia, ib, xm] == pytest.approx(0.05 * math.exp(0.2))
    assert p.Uu[ib, ia, xp] == pytest.approx(0.1 * math.exp(0.1))
    assert p.Uu[ib, ic, xp] == pytest.approx(0.01 * math.e)
    assert p.Uu[ia, ib, xp] == 0.0
    # A would still be first; the recursion stopper hands the next decision to B ...
    assert p.stopper[ia, xm] > 0
    d = p.decide(_state(TINY, set()))
    assert d.assignments[0].task == "B"
    # ... for one decision only.
    p.observe(TaskFailed("B", "robot", 2.0, "failed"))
    p.stopper[:] = 0.0
    assert p.decide(_state(TINY, set())).assignments[0].task == "A"


def test_pass_lowers_confidence_ten_percent_and_strips_component() -> None:
    p = _fresh()
    p.decide(_state(TINY, set()))
    before = p.Uu[0].copy()
    p.observe(TaskDone("A", "robot", 1.0))
    assert p.Uu[0, 1, 1] == pytest.approx(0.9 * before[1, 1])
    assert p.aggregate_U[0, 1, 1] == pytest.approx(0.045)
    assert p.sequence == [("A", "x-", "robot")]
    assert not p.present[0]


def _play(p: FDSPPlanner, product: Product, outcomes: dict[str, int]) -> None:
    """Run one episode by hand; ``outcomes[t]`` = failures before task t succeeds."""
    done: set[str] = set()
    left = dict(outcomes)
    while len(done) < len(product.ids):
        d = p.decide(_state(product, done))
        a = d.assignments[0]
        if left.get(a.task, 0) > 0:
            left[a.task] -= 1
            p.observe(TaskFailed(a.task, a.worker, 0.0, "failed"))
        else:
            done.add(a.task)
            p.observe(TaskDone(a.task, a.worker, 0.0))


def test_outer_loop_eq8_eq9_by_hand() -> None:
    p = _fresh()
    _play(p, TINY, {"A": 1})
    lrn = p.learned
    assert lrn.run_size == 1
    # 003 Eq. (9): F_store + P - (sum P / N_u-contacts) on the 3 contact-interference entries.
    bal = 0.016 / 3
    assert lrn.F_store[0, 1, 1] == pytest.approx(0.1 + 0.005 - bal)
    assert lrn.F_store[1, 0, 0] == pytest.approx(0.2 + 0.01 - bal)
    assert lrn.F_store[1, 2, 0] == pytest.approx(0.05 + 0.001 - bal)
    assert lrn.F_store[0, 1, 0] == 1.0  # impossible entries untouched
    # 003 Eq. (8): U_new = total aggregate U / run size.
    assert np.allclose(lrn.U_init, p.aggregate_U)
    _play_again = _fresh()
    _play_again.learned = lrn
    _play_again.reset(TINY, {"seed": 0, "mc_samples": 1})
    _play(_play_again, TINY, {})
    assert lrn.run_size == 2
    assert np.allclose(lrn.U_init, lrn.total_aggregate_U / 2)


def test_state_file_round_trip(tmp_path) -> None:
    path = tmp_path / "fdsp" / "tiny.json"
    p = _fresh(state_file=str(path))
    _play(p, TINY, {"A": 2, "B": 1})
    assert path.exists()
    got = load_state(path, TINY)
    for k in ("F_store", "total_aggregate_U", "U_init"):
        assert np.array_equal(getattr(got, k), getattr(p.learned, k))
    assert got.run_size == 1 and got.failures.tolist() == [2, 1, 0]
    # A fresh planner (another process) starts from what was learned.
    q = FDSPPlanner()
    q.reset(TINY, {"seed": 0, "state_file": str(path)})
    assert np.array_equal(q.Fu, p.learned.F_store)
    _play(q, TINY, {})
    assert load_state(path, TINY).run_size == 2
    # A state file of another product is refused with a clear line.
    data = json.loads(path.read_text())
    data["ids"] = ["X", "Y", "Z"]
    path.write_text(json.dumps(data))
    with pytest.raises(StateFileError, match="ids"):
        FDSPPlanner().reset(TINY, {"state_file": str(path)})


def _check_sequence(product: Product, seq: list, strict: bool = True) -> None:
    m = build_model(product)
    present = np.ones(len(m.ids), dtype=bool)
    for tid, d, _ in seq:
        i = product.index(tid)
        free = free_directions(m.C3, m.allowed, present)
        assert free[i, m.directions.index(d)], f"{tid} removed {d} while blocked"
        if strict:
            assert m.layer_of[i] <= m.layer_of[present].min(), f"{tid} removed before its layer opened"
        assert all(not present[product.index(a)] for a in product.task(tid).after)
        present[i] = False
    assert not present.any()


@pytest.mark.parametrize("name", ["product_a", "product_b", "product_c"])
def test_sequences_respect_layers_and_contacts(name: str) -> None:
    product = load(name).product
    _, records = evolve(product, 15, seed=3)
    failures = 0
    for r in records:
        assert r["finished"]
        _check_sequence(product, r["sequence"])
        failures += r["failures"]
    assert failures > 0  # the hidden CoFs really drove failures and re-planning


def test_non_strict_layers_still_obey_contacts() -> None:
    product = load("product_c").product
    _, records = evolve(product, 5, seed=0, config={"strict_layers": False, "layer_weight": 0.0})
    seqs = [r["sequence"] for r in records]
    for seq in seqs:
        _check_sequence(product, seq, strict=False)
    m = build_model(product)
    # Some removal ran ahead of its layer: the option really changes the policy.
    assert any(m.layer_of[product.index(b)] < m.layer_of[product.index(a)]
               for seq in seqs for k, (a, _, _) in enumerate(seq) for b, _, _ in seq[k + 1:])


def test_shipped_layers_match_003_tables() -> None:
    def layers(name):
        m = build_model(load(name).product)
        return [sorted(m.ids[i] for i in layer) for layer in m.layers]

    assert layers("product_a") == [["F1", "F2", "F3", "F4"], ["C1", "C2", "C3", "C5"], ["C4"]]  # 003 Sec. 5.2
    assert layers("product_b") == [sorted(x) for x in (["A1", "A2", "E1", "E2", "H1"], ["B", "F", "H2"],
                                                         ["C1", "H3"], ["C2", "H4"], ["D", "H5"], ["G"])]  # Table 7D
    assert layers("product_c") == [sorted(x) for x in (["N1", "N2", "N3", "B4", "B5", "B6", "B7"],
                                                         ["W3", "W4", "B1", "B2", "B3", "W6"],
                                                         ["C1", "S1", "S2", "C2", "W1", "W2", "C3", "C4", "W5"])]
    # Without contact data the layers come from `after` (000 toybox Rules I-II).
    assert layers("toybox") == [["1", "2", "3"], ["4"], ["5", "6", "7"]]


def test_confidence_stays_in_bounds_under_heavy_failures() -> None:
    base = load("product_c").product
    product = with_chance_of_failure(base, {t: (0.5, 0.7) for t in base.ids})
    planner, records = evolve(product, 10, seed=1)
    assert sum(r["failures"] for r in records) > 50
    m = planner.model
    for U in (planner.Uu, planner.learned.U_init):
        assert U.min() >= 0.0 and U.max() <= 1.0
        assert np.all(U[m.U0 == 0] == 0)  # absolutely certain entries stay 0 (003 Sec. 4.5)
        nz = U[m.U0 > 0]
        assert nz.min() >= 0.001 - 1e-12


def test_same_seed_same_sequence_other_seed_differs() -> None:
    product = load("product_b").product
    a = [r["sequence"] for r in evolve(product, 8, seed=5)[1]]
    b = [r["sequence"] for r in evolve(product, 8, seed=5)[1]]
    c = [r["sequence"] for r in evolve(product, 8, seed=6)[1]]
    assert a == b
    assert a != c


def test_raised_cof_moves_parts_later_in_their_layer() -> None:
    """003 Example 2b: E1, E2, F with doubled CoF end up later than under 2a (Tables 7-8)."""
    base = load("product_b").product
    raised = with_chance_of_failure(base, {"E1": (0.16, 0.40), "E2": (0.16, 0.40), "F": (0.16, 0.40)})

    def ranks(product, seed):
        planner, _ = evolve(product, 60, seed=seed)
        seq = [t for t, _ in planner.recommended()["planned"]["sequence"]]
        return sum(seq.index(t) for t in ("E1", "E2", "F"))

    assert sum(ranks(raised, s) for s in (0, 1, 2)) > sum(ranks(base, s) for s in (0, 1, 2))


def test_handover_after_failures_goes_to_human() -> None:
    base = load("product_a").product
    product = with_chance_of_failure(base, {"F2": (1.0, 1.0)})
    _, records = evolve(product, 3, seed=0, config={"handover_after": 2})
    for r in records:
        assert r["finished"]
        assert r["failed_tasks"].count("F2") == 2
        assert ["F2", "y-", "human"] in r["sequence"]


def test_learned_handover_lowers_robot_failures() -> None:
    base = load("product_a").product
    product = with_chance_of_failure(base, {"F2": (0.6, 0.8), "C3": (0.6, 0.8)})
    _, records = evolve(product, 30, seed=0, config={"handover_rate": 0.4})
    first = np.mean([r["failures"] for r in records[:5]])
    last = np.mean([r["failures"] for r in records[-10:]])
    assert last < first
    # The two seized parts are handed to the human for good; a part the early draws made look bad may
    # join them (the Wilson bound on a handful of attempts), but never more than one.
    for r in records[-10:]:
        human = {tid for tid, _, w in r["sequence"] if w == "human"}
        assert {"F2", "C3"} <= human and len(human) <= 3, r["sequence"]


def test_hazardous_only_robot_rusted_only_human_in_parallel_cell() -> None:
    tasks = (
        Task("1", "hazard", "screw", (0.40, -0.10, 0.02), hazardous=True),
        Task("2", "rusted", "screw", (0.50, 0.12, 0.02), condition="rusted"),
        Task("3", "plain", "screw", (0.45, 0.0, 0.02), after=("1", "2")),
    )
    product = Product("mixed", tasks, CellSpec(mode="parallel"))
    _, records = evolve(product, 2, seed=0)
    for r in records:
        who = {t: w for t, _, w in r["sequence"]}
        assert who == {"1": "robot", "2": "human", "3": "robot"}


def test_and_or_alternatives_skip_ruled_out_tasks_and_close_the_episode() -> None:
    """002-style products: one of two alternatives is done, OR precedence honoured, outer loop still runs."""
    tasks = (
        Task("1", "cover", "part", (0.40, 0.0, 0.05)),
        Task("2", "plate with module", "part", (0.45, 0.05, 0.04), after=("1",), exclusive_with=("3",)),
        Task("3", "module first", "part", (0.45, -0.05, 0.04), after=("1",), exclusive_with=("2",)),
        Task("4", "bare plate", "part", (0.50, 0.0, 0.03), after_any=("3",)),
        Task("5", "base", "part", (0.50, 0.1, 0.02), after_any=("2", "4")),
    )
    product = Product("alt", tasks, CellSpec(mode="sequential"))
    planner, records = evolve(product, 3, seed=0)
    assert planner.learned.run_size == 3
    for r in records:
        assert r["finished"]
        order = [t for t, _, _ in r["sequence"]]
        assert ("2" in order) != ("3" in order)
        if "3" in order:
            assert order.index("4") > order.index("3")
        assert order[-1] == "5"
