"""Baseline planners: ``greedy-v1`` and ``random-v1``."""

from __future__ import annotations

import math

import numpy as np

from planner.base import PlannerBase
from planner.domain import Assignment, CellState, Decision, Task, Vec3, available, may_do


def _dist(a: Vec3, b: Vec3) -> float:
    return math.dist(a, b)


def _safe_from(task: Task, others: list[tuple[Vec3, float]]) -> bool:
    return all(_dist(task.position, p) >= r for p, r in others)


class GreedyPlanner(PlannerBase):
    """Nearest allowed task for each free worker.

    A task a worker failed goes to the other worker next time, where it may do it.

    "Nearest" is by the time to finish it (travel at the worker's speed plus
    its working time), so a slow cobot does not take a far screw the human
    would finish first. In parallel mode a worker never picks a task within
    the human's safety range (001 Eq. 1) of where the other worker is or is
    going. In sequential mode only the single best (worker, task) pair is
    dispatched.
    """

    id = "greedy-v1"
    config_keys = ()

    def _allowed(self, worker: str, task: Task, state: CellState) -> bool:
        """``may_do``, and not a task this worker already failed when the other worker may do it instead
        (a failure the planner observed: e.g. a rusted screw the cobot could not loosen goes to the human)."""
        cell = self.product.cell
        if not may_do(worker, task, cell):
            return False
        other = "robot" if worker == "human" else "human"
        failed_here = any(f.task == task.id and f.worker == worker for f in state.failures)
        return not (failed_here and may_do(other, task, cell))

    def _eta(self, worker: str, task: Task, state: CellState) -> float:
        cell = self.product.cell
        speed = cell.hand_speed if worker == "human" else cell.ee_speed
        work = task.human_time if worker == "human" else task.robot_time
        return _dist(state.workers[worker].position, task.position) / speed + work

    def decide(self, state: CellState) -> Decision:
        product = self.product
        cell = product.cell
        pool = [t for t in available(product, state.done, state.remaining)]
        free = state.free_workers()
        if cell.mode == "sequential":
            best = None
            for w in free:
                for t in pool:
                    if self._allowed(w, t, state):
                        key = (self._eta(w, t, state), w, t.id)
                        if best is None or key < best:
                            best = key
            if best is None:
                return Decision(())
            return Decision((Assignment(best[2], best[1]),), cost=best[0])
        taken: set[str] = set()
        out: list[Assignment] = []
        # Occupied spots: busy workers' targets, guarded by the human's safety range.
        guards: list[tuple[Vec3, float]] = []
        for w, ws in state.workers.items():
            if ws.busy and ws.task is not None:
                t = product.task(ws.task)
                guards.append((t.position, cell.sr2 if (w == "human" and t.rusted) else cell.sr1))
        for w in free:
            options = sorted(
                ((self._eta(w, t, state), t.id, t) for t in pool
                 if t.id not in taken and self._allowed(w, t, state) and _safe_from(t, guards)),
            )
            if not options:
                continue
            _, tid, task = options[0]
            taken.add(tid)
            out.append(Assignment(tid, w))  # type: ignore[arg-type]
            guards.append((task.position, cell.sr2 if (w == "human" and task.rusted) else cell.sr1))
        return Decision(tuple(out))


class RandomPlanner(PlannerBase):
    """A uniformly random allowed task for each free worker (seeded by ``config['seed']``)."""

    id = "random-v1"
    config_keys = ()

    def reset(self, product, config=None) -> None:
        super().reset(product, config)
        self.rng = np.random.default_rng(int(self.config.get("seed", 0)))

    def decide(self, state: CellState) -> Decision:
        product = self.product
        cell = product.cell
        pool = available(product, state.done, state.remaining)
        free = state.free_workers()
        if cell.mode == "sequential":
            pairs = [(w, t.id) for w in free for t in pool if may_do(w, t, cell)]
            if not pairs:
                return Decision(())
            w, tid = pairs[int(self.rng.integers(len(pairs)))]
            return Decision((Assignment(tid, w),))  # type: ignore[arg-type]
        out: list[Assignment] = []
        taken: set[str] = set()
        guards: list[tuple[Vec3, float]] = []
        for ws in state.workers.values():
            if ws.busy and ws.task is not None:
                guards.append((product.task(ws.task).position, cell.sr1))
        for w in free:
            options = [t for t in pool if t.id not in taken and may_do(w, t, cell) and _safe_from(t, guards)]
            if not options:
                continue
            t = options[int(self.rng.integers(len(options)))]
            taken.add(t.id)
            out.append(Assignment(t.id, w))  # type: ignore[arg-type]
            guards.append((t.position, cell.sr1))
        return Decision(tuple(out))
