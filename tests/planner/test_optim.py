"""Pareto utilities, hypervolume, PSO-Pareto (001 Sec. 4.2) and the NSGA-II comparison."""

from __future__ import annotations

import numpy as np
import pytest

from planner.optim.nsga import nsga2
from planner.optim.objective import WeightObjective, evaluate_weights, split
from planner.optim.pareto import Archive, Normaliser, dominates, grid_density, hypervolume, nondominated_mask
from planner.optim.pso_pareto import BLOCKS, choose_leader, project_simplex, pso_pareto
from twin.core.scenario import load


def test_dominance_is_eq_14_to_16() -> None:
    assert dominates([1.0, 1.0], [1.0, 2.0])      # Eq. (14)
    assert dominates([1.0, 1.0], [2.0, 1.0])      # Eq. (15)
    assert dominates([1.0, 1.0], [2.0, 2.0])      # Eq. (16)
    assert not dominates([1.0, 1.0], [1.0, 1.0])
    assert not dominates([1.0, 3.0], [2.0, 2.0])


def test_archive_members_are_mutually_non_dominated() -> None:
    rng = np.random.default_rng(0)
    a = Archive(max_size=30)
    for _ in range(20):
        f = rng.random((25, 2))
        a.add(rng.random((25, 7)), f)
        for i in range(len(a)):
            for j in range(len(a)):
                assert not dominates(a.f[i], a.f[j])
    assert 0 < len(a) <= 30
    # Everything ever added is dominated by, or equal to, some member.
    f = rng.random((200, 2))
    a2 = Archive(max_size=1000)
    a2.add(np.zeros((200, 7)), f)
    for p in f:
        assert any(dominates(m, p) or np.allclose(m, p) for m in a2.f)


def test_infeasible_points_never_enter_the_archive() -> None:
    a = Archive()
    a.add(np.zeros((2, 7)), np.array([[np.inf, np.inf], [1.0, 2.0]]))
    assert len(a) == 1 and a.f[0].tolist() == [1.0, 2.0]


def _grid_hv(points: np.ndarray, ref: np.ndarray, n: int) -> float:
    axes = [(np.arange(n) + 0.5) / n * r for r in ref]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(ref))
    dom = np.zeros(len(grid), dtype=bool)
    for p in points:
        dom |= np.all(grid >= p, axis=1)
    return float(dom.mean() * np.prod(ref))


def test_hypervolume_2d_matches_a_brute_force_grid() -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        pts = rng.random((12, 2))
        ref = np.array([1.0, 1.0])
        assert hypervolume(pts, ref) == pytest.approx(_grid_hv(pts, ref, 400), abs=5e-3)
    assert hypervolume(np.array([[0.5, 0.5]]), (1.0, 1.0)) == pytest.approx(0.25)
    assert hypervolume(np.array([[2.0, 0.5]]), (1.0, 1.0)) == 0.0


def test_hypervolume_3d_uses_pymoo_and_matches_a_grid() -> None:
    rng = np.random.default_rng(2)
    pts = rng.random((8, 3))
    ref = np.array([1.0, 1.0, 1.0])
    assert hypervolume(pts, ref) == pytest.approx(_grid_hv(pts, ref, 60), abs=2e-2)


def test_nondominated_mask_and_density() -> None:
    f = np.array([[1, 4], [2, 2], [4, 1], [3, 3], [2, 2]], dtype=float)
    assert nondominated_mask(f).tolist() == [True, True, True, False, True]
    d = grid_density(np.array([[0.0, 0.0], [0.01, 0.01], [1.0, 1.0]]), divisions=10)
    assert d.tolist() == [2, 2, 1]


def test_leader_is_a_dominating_member_in_the_least_crowded_cell() -> None:
    rng = np.random.default_rng(0)
    front_f = np.array([[0.0, 1.0], [0.05, 0.95], [0.5, 0.5], [1.0, 0.0]])
    front_x = np.arange(4, dtype=float)[:, None]
    # A particle at (0.6, 0.6) is dominated only by (0.5, 0.5): the filtering strategy must pick it.
    assert choose_leader(front_x, front_f, np.array([0.6, 0.6]), rng, 10)[0] == 2
    # A non-dominated particle sees the whole front; the crowded cell (first two) is avoided.
    picks = {choose_leader(front_x, front_f, np.array([0.0, 1.0]), rng, 10)[0] for _ in range(30)}
    assert picks <= {2.0, 3.0}


def test_projection_onto_the_simplex() -> None:
    rng = np.random.default_rng(4)
    v = rng.normal(size=(100, 4))
    p = project_simplex(v)
    assert np.all(p >= 0) and np.allclose(p.sum(axis=1), 1.0)
    # Closest point: no random simplex point is nearer.
    cand = rng.dirichlet(np.ones(4), size=2000)
    for row, proj in zip(v[:10], p[:10], strict=True):
        assert np.linalg.norm(row - proj) <= np.min(np.linalg.norm(cand - row, axis=1)) + 1e-9


def _toy(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two conflicting objectives of the weights: pull w_h1 and w_c1 up versus down."""
    f1 = 1.0 - X[:, 0] + 0.5 * X[:, 4]
    f2 = X[:, 0] + 0.5 * (1.0 - X[:, 4]) + 0.1 * X[:, 1]
    return np.stack([f1, f2], axis=1), np.ones(len(X), dtype=bool)


def test_pso_particles_stay_on_the_simplices_and_the_front_improves() -> None:
    res = pso_pareto(_toy, population=12, iterations=15, seed=3, keep_positions=True)
    assert len(res.positions) == 16
    for X in res.positions:
        assert np.all(X >= -1e-12)
        for a, b in BLOCKS:
            assert np.allclose(X[:, a:b].sum(axis=1), 1.0)
    for i in range(len(res.archive)):
        for j in range(len(res.archive)):
            assert not dominates(res.archive.f[i], res.archive.f[j])
    norm = Normaliser((0.0, 0.0), (1.5, 1.6))
    assert norm.hv(res.history[-1].front) > norm.hv(res.history[0].front)
    assert res.evaluations == 12 * 16
    again = pso_pareto(_toy, population=12, iterations=15, seed=3)
    assert np.array_equal(again.archive.f, res.archive.f)


def test_nsga2_runs_on_the_same_space() -> None:
    res = nsga2(_toy, population=10, evaluations=60, seed=0)
    assert res.evaluations >= 60 and len(res.archive) > 0
    for a, b in BLOCKS:
        assert np.allclose(res.archive.x[:, a:b].sum(axis=1), 1.0)


def test_objective_is_the_evaluator_and_a_pool_gives_the_same_numbers() -> None:
    product = load("stackelberg_case1").product
    rng = np.random.default_rng(0)
    X = np.hstack([rng.dirichlet(np.ones(4), 6), rng.dirichlet(np.ones(3), 6)])
    F1, ok1 = WeightObjective(product)(X)
    with WeightObjective(product, workers=2) as obj:
        F2, ok2 = obj(X)
    assert np.array_equal(ok1, ok2)
    assert np.array_equal(F1[ok1], F2[ok2])
    o = evaluate_weights(product, "stackelberg-v1", X[0])
    if o.feasible:
        assert F1[0].tolist() == [o.makespan_s, o.safety_index]
    assert split(X[0])["w_h"] == pytest.approx(list(X[0, :4]))
