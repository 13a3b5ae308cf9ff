"""Baseline planners: ``greedy-v1`` and ``random-v1``."""

from __future__ import annotations

import math

import numpy as np

from planner import rules
from planner.base import PlannerBase
from planner.domain import Assignment, CellState, Decision, Task


class GreedyPlanner(PlannerBase):
    """Nearest allowed task for each free worker.

    A task a worker failed goes to the other worker next time, where it may do it.

    "Nearest" is by the time to finish it (travel at the worker's speed plus
    its working time), so a slow cobot does not take a far screw the human
    would finish first. Options are what the rule book admits
    (``planner.rules.startable``); in parallel mode a worker never picks a
    task within the human's safety range in force (001 Eq. 1,
    ``planner.rules.clear_of``) of where the other worker is or is going. In
    sequential mode only the single best (worker, task) pair is dispatched.
    """

    id = "greedy-v1"
    config_keys = ()

    def _allowed(self, worker: str, task: Task, state: CellState) -> bool:
        """Not a task this worker already failed when the other worker may do it instead (a failure the
        planner observed: e.g. a rusted screw the cobot could not loosen goes to the human)."""
        other = "robot" if worker == "human" else "human"
        failed_here = any(f.task == task.id and f.worker == worker for f in state.failures)
        return not (failed_here and rules.may_do(other, task, self.product.cell)
                    and (task.id, other) not in state.blocked)

    def _eta(self, worker: str, task: Task, state: CellState) -> float:
        cell = self.product.cell
        speed = cell.hand_speed if worker == "human" else cell.ee_speed
        work = task.human_time if worker == "human" else task.robot_time
        return math.dist(state.workers[worker].position, task.position) / speed + work

    def decide(self, state: CellState) -> Decision:
        product = self.product
        free = state.free_workers()
        if product.cell.mode == "sequential":
            best = None
            for w in free:
                for t in rules.startable(product, state, w):
                    if self._allowed(w, t, state):
                        key = (self._eta(w, t, state), w, t.id)
                        if best is None or key < best:
                            best = key
            if best is None:
                return Decision(())
            return Decision((Assignment(best[2], best[1]),), cost=best[0])
        out: list[Assignment] = []
        # Occupied spots: busy workers' targets and this round's picks (001 Eq. 1 via the rule book).
        others = rules.occupied(product, state)
        for w in free:
            options = sorted(
                (self._eta(w, t, state), t.id, t) for t in rules.startable(product, state, w, taken=out)
                if self._allowed(w, t, state) and rules.clear_of(product, w, t, others)
            )
            if not options:
                continue
            _, tid, task = options[0]
            out.append(Assignment(tid, w))  # type: ignore[arg-type]
            others.append((w, task))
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
        free = state.free_workers()
        if product.cell.mode == "sequential":
            pairs = [(w, t.id) for w in free for t in rules.startable(product, state, w)]
            if not pairs:
                return Decision(())
            w, tid = pairs[int(self.rng.integers(len(pairs)))]
            return Decision((Assignment(tid, w),))  # type: ignore[arg-type]
        out: list[Assignment] = []
        others = rules.occupied(product, state)
        for w in free:
            options = [t for t in rules.startable(product, state, w, taken=out)
                       if rules.clear_of(product, w, t, others)]
            if not options:
                continue
            t = options[int(self.rng.integers(len(options)))]
            out.append(Assignment(t.id, w))  # type: ignore[arg-type]
            others.append((w, t))
        return Decision(tuple(out))
