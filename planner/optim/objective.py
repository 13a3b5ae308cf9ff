"""Objectives T and S (001 Eq. 12-13) of a weighted game planner, from the fast kinematic evaluator.

A decision vector is the seven weights ``(w_h1..w_h4, w_c1..w_c3)`` of 001
Sec. 4.2. One evaluation runs the planner with those weights over the
product in ``planner.evaluator.evaluate`` and returns ``(T, S)``; a run that
does not finish (the workers give up, 001 Sec. 5.2.2.2) or in which the
cobot works inside the human's safety range is infeasible and gets
``(inf, inf)``. Evaluations of a batch can be spread over a process pool.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.domain import Product

N_H, N_C = 4, 3
DIM = N_H + N_C


def split(x: np.ndarray) -> dict[str, list[float]]:
    """A 7-vector as the planner's ``weights`` configuration."""
    x = np.asarray(x, dtype=float)
    return {"w_h": [float(v) for v in x[:N_H]], "w_c": [float(v) for v in x[N_H:DIM]]}


def to_simplices(x: np.ndarray) -> np.ndarray:
    """Rescale each weight block onto its simplex (negative parts clipped; an all-zero block -> uniform)."""
    x = np.clip(np.atleast_2d(np.asarray(x, dtype=float)), 0.0, None).copy()
    for a, b in ((0, N_H), (N_H, DIM)):
        s = x[:, a:b].sum(axis=1, keepdims=True)
        x[:, a:b] = np.where(s > 1e-12, x[:, a:b] / np.where(s > 1e-12, s, 1.0), 1.0 / (b - a))
    return x


@dataclass(frozen=True)
class WeightsOutcome:
    makespan_s: float
    safety_index: float
    feasible: bool
    reason: str = ""


def evaluate_weights(product: Product, planner_id: str, x: np.ndarray, seed: int = 0,
                     config: Mapping[str, Any] | None = None) -> WeightsOutcome:
    """One episode of ``planner_id`` with weights ``x``; see the module docstring."""
    from planner.evaluator import evaluate

    cfg = {"seed": seed, "give_up": True, **(config or {}), "weights": split(x)}
    planner = _planner(planner_id)
    planner.reset(product, cfg)
    res = evaluate(product, planner, planner_id=planner_id, seed=seed, record_latency=False)
    # A breach of the safety range, or any rule the rule book refused (planner.rules); a stall is unfinished.
    bad = [str(v.kind) for v in res.violations if str(v.kind) != "ssm"]
    if not res.finished or bad:
        return WeightsOutcome(res.makespan_s, res.safety_index, False, ",".join(bad) or res.end_reason)
    return WeightsOutcome(res.makespan_s, res.safety_index, True)


_WORKER: dict[str, Any] = {}
_CLASSES: dict[str, type] = {}
_PLANNERS: dict[str, Any] = {}


def _planner(planner_id: str) -> Any:
    """One planner object per id and process, re-``reset`` for every weight vector (keeps its caches warm)."""
    if planner_id not in _PLANNERS:
        _PLANNERS[planner_id] = _planner_class(planner_id)()
    return _PLANNERS[planner_id]


def _planner_class(planner_id: str) -> type:
    """Resolve the registry entry once per process (entry-point discovery is slow)."""
    if planner_id not in _CLASSES:
        from planner.registry import load_class

        _CLASSES[planner_id] = load_class(planner_id)
    return _CLASSES[planner_id]


def _init_worker(product: Product, planner_id: str, seed: int, config: Mapping[str, Any] | None) -> None:
    _WORKER.update(product=product, planner_id=planner_id, seed=seed, config=config)


def _eval_chunk(xs: np.ndarray) -> list[tuple[float, float, bool]]:
    out = []
    for x in xs:
        o = evaluate_weights(_WORKER["product"], _WORKER["planner_id"], x, _WORKER["seed"], _WORKER["config"])
        out.append((o.makespan_s, o.safety_index, o.feasible))
    return out


class WeightObjective:
    """Batch objective ``X (n x 7) -> F (n x 2), feasible (n,)``, optionally over ``workers`` processes.

    Use as a context manager when ``workers > 1`` so the pool is shut down.
    """

    def __init__(self, product: Product, planner_id: str = "stackelberg-v1", *, seed: int = 0,
                 config: Mapping[str, Any] | None = None, workers: int = 1) -> None:
        self.product = product
        self.planner_id = planner_id
        self.seed = seed
        self.config = dict(config or {})
        self.workers = max(1, int(workers))
        self.evaluations = 0
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> WeightObjective:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def _rows(self, X: np.ndarray) -> list[tuple[float, float, bool]]:
        if self.workers == 1 or len(X) < 2 * self.workers:
            _init_worker(self.product, self.planner_id, self.seed, self.config)
            return _eval_chunk(X)
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, initializer=_init_worker,
                initargs=(self.product, self.planner_id, self.seed, self.config))
        chunks = np.array_split(X, self.workers)
        rows: list[tuple[float, float, bool]] = []
        for part in self._pool.map(_eval_chunk, chunks):
            rows += part
        return rows

    def __call__(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        rows = self._rows(X)
        self.evaluations += len(X)
        F = np.array([[t, s] for t, s, _ in rows], dtype=float).reshape(-1, 2)
        ok = np.array([f for _, _, f in rows], dtype=bool)
        F[~ok] = np.inf
        return F, ok


def default_workers() -> int:
    return max(1, min(4, (os.cpu_count() or 1)))
