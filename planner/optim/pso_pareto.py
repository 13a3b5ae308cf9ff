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
    f = np.asarray(front_f, dtype=float)
    return front_x[_leader(_dominators(f, np.atleast_2d(f_i))[0], grid_density(f, divisions).tolist(), rng)]


def _dominators(front_f: np.ndarray, F: np.ndarray) -> list[list[bool]]:
    """Per row of ``F``: which front members dominate it (001 Eq. 14-16), all of them for a row that is not
    finite (an infeasible particle follows the whole front)."""
    dom = (np.logical_and.reduce(front_f[None, :, :] <= F[:, None, :], axis=2)
           & np.logical_or.reduce(front_f[None, :, :] < F[:, None, :], axis=2))
    dom[~np.logical_and.reduce(np.isfinite(F), axis=1)] = True
    return dom.tolist()


def _leader(dominators: list[bool], density: list[int], rng: np.random.Generator) -> int:
    """The filtering strategy's pick (001 Sec. 4.2.2): among the dominators (everyone when none dominates), one
    of those in the least crowded grid cell, drawn from the run's generator; plain lists, one particle at a time."""
    cand = [m for m, d in enumerate(dominators) if d] or range(len(dominators))
    low = min(density[m] for m in cand)
    best = [m for m in cand if density[m] == low]
    return best[int(rng.integers(len(best)))]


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
        # Leaders and random numbers particle by particle, in the generator's order; then Eq. (18) for the swarm.
        G, P, R = X.copy(), X.copy(), np.empty((population, 2, len(BLOCKS)))
        if len(archive.f):
            g_dom, g_dens = _dominators(archive.f, F), grid_density(archive.f, grid).tolist()
        for i in range(population):
            if len(archive.f):
                G[i] = archive.x[_leader(g_dom[i], g_dens, rng)]
            own = personal[i]
            if len(own.f):
                P[i] = own.x[_leader(_dominators(own.f, F[i:i + 1])[0], grid_density(own.f, grid).tolist(), rng)]
            R[i] = rng.random((2, len(BLOCKS)))
        V_new = np.empty_like(V)
        for b, (lo, hi) in enumerate(BLOCKS):
            V_new[:, lo:hi] = (c * V[:, lo:hi] + (c1 * R[:, 0, b])[:, None] * (P[:, lo:hi] - X[:, lo:hi])
                               + (c2 * R[:, 1, b])[:, None] * (G[:, lo:hi] - X[:, lo:hi]))   # 001 Eq. (18)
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
