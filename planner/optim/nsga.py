"""NSGA-II (pymoo) on the same weight problem: the comparison of 001 Sec. 5.2.2.4.

Decision variables are the seven weights in [0, 1]; a repair operator
rescales each block onto its simplex before evaluation, so NSGA-II searches
exactly the space PSO-Pareto does. Crossover rate 0.9 and mutation rate 0.1
as in the paper (SBX applied with probability 0.9 per mating; polynomial
mutation with probability 0.1 per variable). Infeasible runs get a positive
constraint value, so pymoo's constraint domination ranks them last.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from planner.optim.objective import DIM, to_simplices
from planner.optim.pareto import Archive
from planner.optim.pso_pareto import PsoResult, Snapshot


def nsga2(
    objective: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    *,
    population: int = 30,
    evaluations: int = 1530,
    seed: int = 0,
    callback: Callable[[Snapshot], None] | None = None,
) -> PsoResult:
    """Run pymoo's NSGA-II for ``evaluations`` objective calls; same result shape as ``pso_pareto``."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.core.repair import Repair
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.optimize import minimize

    archive = Archive()
    history: list[Snapshot] = []
    all_f: list[np.ndarray] = []
    t0 = time.perf_counter()
    count = [0, 0]

    class SimplexRepair(Repair):
        def _do(self, problem, X, **kwargs):
            return to_simplices(X)

    class WeightProblem(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=DIM, n_obj=2, n_constr=1, xl=0.0, xu=1.0)

        def _evaluate(self, X, out, *args, **kwargs):
            X = to_simplices(X)
            F, ok = objective(X)
            archive.add(X, F)
            all_f.append(F)
            count[0] += len(X)
            count[1] += 1
            snap = Snapshot(count[1] - 1, count[0], time.perf_counter() - t0, archive.f.copy())
            history.append(snap)
            if callback:
                callback(snap)
            big = np.where(ok[:, None], F, 1e9)
            out["F"] = big
            out["G"] = np.where(ok, -1.0, 1.0)[:, None]

    algorithm = NSGA2(pop_size=population, crossover=SBX(prob=0.9, eta=15), mutation=PM(prob_var=0.1, eta=20),
                      repair=SimplexRepair(), eliminate_duplicates=True)
    minimize(WeightProblem(), algorithm, ("n_eval", evaluations), seed=seed, verbose=False)
    res = PsoResult(archive, history, count[0], time.perf_counter() - t0,
                    np.vstack(all_f) if all_f else np.zeros((0, 2)))
    return res
