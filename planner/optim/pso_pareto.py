"""PSO-Pareto (001 Sec. 4.2): multi-objective particle swarm on the weight simplices.

A particle is the weight vector ``(w_h1..w_h4, w_c1..w_c3)``; its two blocks
live on the simplices sum w_h = 1 and sum w_c = 1 (Sec. 4.2.1), so every
velocity block sums to zero. Readings:

* Eq. (18) uses one random number r1 and one r2 per particle and block
  (per-component random numbers would break sum v = 0, Fig. 4).
* Eq. (19) is read as ``w(k+1) = w(k) + v(k+1)`` (standard PSO; the printed
  ``v(k)`` would ignore the new velocity). A position that leaves the simplex
  is projected back onto it (Euclidean projection, which keeps the sum) and
  the velocity is set to the step actually taken, so it still sums to zero.
* gBest (Sec. 4.2.2): the filtering strategy keeps the archive members that
  dominate the particle's current objectives (all members if none does,
  i.e. the particle is itself non-dominated); among them the one in the
  least crowded grid cell wins (cells of size dt x ds = range / ``grid``
  per objective); ties are broken by the run's RNG. pBest is chosen the same
  way from the particle's own non-dominated history.
* The inertia factor falls linearly from c_max to c_min, Eq. (20), with
  Table 13's c_max = 0.9, c_min = 0.5, c1 = c2 = 2.
* Infeasible evaluations (unfinished runs, separation violations) never
  enter an archive.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.optim.objective import DIM, N_H
from planner.optim.pareto import Archive, grid_density

BLOCKS = ((0, N_H), (N_H, DIM))


def project_simplex(v: np.ndarray) -> np.ndarray:
    """Euclidean projection of each row of ``v`` onto the probability simplex (Duchi et al. 2008)."""
    v = np.atleast_2d(np.asarray(v, dtype=float))
    n = v.shape[1]
    u = -np.sort(-v, axis=1)
    css = np.cumsum(u, axis=1) - 1.0
    idx = np.arange(1, n + 1)
    cond = u - css / idx > 0
    rho = n - 1 - np.argmax(cond[:, ::-1], axis=1)
    theta = css[np.arange(len(v)), rho] / (rho + 1)
    return np.maximum(v - theta[:, None], 0.0)


def project_blocks(x: np.ndarray) -> np.ndarray:
    x = np.atleast_2d(np.asarray(x, dtype=float)).copy()
    for a, b in BLOCKS:
        x[:, a:b] = project_simplex(x[:, a:b])
    return x


def random_positions(rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform on each simplex (flat Dirichlet)."""
    return np.hstack([rng.dirichlet(np.ones(b - a), size=n) for a, b in BLOCKS])


def random_velocities(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    """Zero-sum velocity blocks (Sec. 4.2.1: sum v_h = 0, sum v_c = 0)."""
    v = rng.normal(0.0, scale, size=(n, DIM))
    for a, b in BLOCKS:
        v[:, a:b] -= v[:, a:b].mean(axis=1, keepdims=True)
    return v


@dataclass
class Snapshot:
    iteration: int
    evaluations: int
    elapsed_s: float
    front: np.ndarray


@dataclass
class PsoResult:
    archive: Archive
    history: list[Snapshot] = field(default_factory=list)
    evaluations: int = 0
    elapsed_s: float = 0.0
    all_f: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    positions: list[np.ndarray] = field(default_factory=list)


def choose_leader(front_x: np.ndarray, front_f: np.ndarray, f_i: np.ndarray, rng: np.random.Generator,
                  divisions: int) -> np.ndarray | None:
    """001 Sec. 4.2.2: filtering strategy, then the least dense grid cell."""
    if len(front_f) == 0:
        return None
    return _leader(front_x, front_f, grid_density(front_f, divisions), f_i, rng)


def _leader(front_x: np.ndarray, front_f: np.ndarray, density: np.ndarray, f_i: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
    """:func:`choose_leader` on a non-empty front whose grid density is known (the swarm's archive is the same
    front for every particle of an iteration)."""
    if np.all(np.isfinite(f_i)):
        dom = np.all(front_f <= f_i, axis=1) & np.any(front_f < f_i, axis=1)   # 001 Eq. (14)-(16)
    else:
        dom = np.ones(len(front_f), dtype=bool)
    cand = np.flatnonzero(dom) if np.any(dom) else np.arange(len(front_f))
    dens = density[cand]
    best = cand[dens == dens.min()]
    return front_x[int(best[int(rng.integers(len(best)))])]


def pso_pareto(
    objective: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    *,
    population: int = 30,
    iterations: int = 50,
    seed: int = 0,
    c_max: float = 0.9,
    c_min: float = 0.5,
    c1: float = 2.0,
    c2: float = 2.0,
    grid: int = 10,
    v0: float = 0.05,
    archive_size: int = 100,
    callback: Callable[[Snapshot], None] | None = None,
    keep_positions: bool = False,
) -> PsoResult:
    """Run PSO-Pareto; ``objective(X) -> (F, feasible)`` for a batch of positions (minimise every column)."""
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    X = random_positions(rng, population)
    V = random_velocities(rng, population, v0)
    F, _ = objective(X)
    evals = len(X)
    archive = Archive(max_size=archive_size, divisions=grid)
    archive.add(X, F)
    personal = []
    for i in range(population):
        a = Archive(max_size=archive_size, divisions=grid)
        a.add(X[i], F[i])
        personal.append(a)
    all_f = [F]
    res = PsoResult(archive)
    if keep_positions:
        res.positions.append(X.copy())
    snap = Snapshot(0, evals, time.perf_counter() - t0, archive.f.copy())
    res.history.append(snap)
    if callback:
        callback(snap)
    for k in range(iterations):
        c = c_max - k * (c_max - c_min) / iterations                      # 001 Eq. (20)
        V_new = np.empty_like(V)
        density = grid_density(archive.f, grid) if len(archive.f) else None
        for i in range(population):
            g = None if density is None else _leader(archive.x, archive.f, density, F[i], rng)
            p = choose_leader(personal[i].x, personal[i].f, F[i], rng, grid)
            g = X[i] if g is None else g
            p = X[i] if p is None else p
            r = rng.random((2, len(BLOCKS)))
            for b, (lo, hi) in enumerate(BLOCKS):
                V_new[i, lo:hi] = (c * V[i, lo:hi] + c1 * r[0, b] * (p[lo:hi] - X[i, lo:hi])
                                   + c2 * r[1, b] * (g[lo:hi] - X[i, lo:hi]))   # 001 Eq. (18)
        X_new = project_blocks(X + V_new)                                 # 001 Eq. (19), kept on the simplices
        V = X_new - X
        X = X_new
        F, _ = objective(X)
        evals += len(X)
        archive.add(X, F)
        for i in range(population):
            personal[i].add(X[i], F[i])
        all_f.append(F)
        if keep_positions:
            res.positions.append(X.copy())
        snap = Snapshot(k + 1, evals, time.perf_counter() - t0, archive.f.copy())
        res.history.append(snap)
        if callback:
            callback(snap)
    res.evaluations = evals
    res.elapsed_s = time.perf_counter() - t0
    res.all_f = np.vstack(all_f)
    return res
