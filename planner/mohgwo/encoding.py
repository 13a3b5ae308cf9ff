"""002 Fig. 2 four-vector wolf and the constraint-repairing decoder of Sec. III-C.

A wolf is (sequence, execution, robot, operator). ``sequence`` is a
permutation of the model's task indices, the three others are bit vectors
indexed by task (not by position, so a reordering never scrambles who does
what). The decoder is the paper's initialisation steps 1-4, applied after
every position update too, so every wolf -- and hence every archive member --
decodes into a feasible plan:

1. read the executed tasks in sequence order (``execution`` = 1);
2. drop a task that is exclusive (E, Eq. 16) with an earlier executed one;
3. make precedence hold (F, Eq. 17): a missing AND predecessor, or one OR
   predecessor when none is executed, is added and moved to the left of the
   task (its execution bit set to 1); a task whose predecessors cannot be
   added without breaking exclusivity is dropped. Outside ``selective`` mode
   the plan is then completed: every task that can still be added is;
4. allocate: ``robot`` bit 1 -> robot, 0 -> operator, forced where only one
   worker may do the task (Eq. 12-14); ``operator`` = 1 - ``robot`` on
   executed tasks and both 0 elsewhere (Eq. 11).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.domain import Worker
from planner.mohgwo.model import Model


@dataclass(frozen=True)
class Wolf:
    """A decoded wolf: its four vectors, its plan and its objectives (f1, f2, f3)."""

    sequence: tuple[int, ...]
    execution: tuple[int, ...]
    robot: tuple[int, ...]
    plan: tuple[tuple[int, Worker], ...]
    objectives: tuple[float, float, float]

    @property
    def operator(self) -> tuple[int, ...]:
        executed = {j for j, _ in self.plan}
        return tuple(int(j in executed and not self.robot[j]) for j in range(len(self.robot)))

    @property
    def minimised(self) -> tuple[float, float, float]:
        """Objectives as minimised by the optimiser: (-f1, f2, f3)."""
        f1, f2, f3 = self.objectives
        return (-f1, f2, f3)

    def vectors(self, model: Model) -> dict[str, list]:
        """The four vectors of 002 Fig. 2 in sequence order, with task ids in the first."""
        return {
            "sequence": [model.ids[j] for j in self.sequence],
            "execution": [int(self.execution[j]) for j in self.sequence],
            "robot": [int(self.execution[j] and self.robot[j]) for j in self.sequence],
            "operator": [self.operator[j] for j in self.sequence],
        }


def _compatible(model: Model, j: int, chosen: set[int]) -> bool:
    return not (model.excl[j] & chosen)


def decode(model: Model, sequence, execution, robot) -> Wolf:
    """Repair (steps 1-4 above) and evaluate one wolf."""
    m = model.m
    seq = [int(j) for j in sequence]
    exe = [int(b) for b in execution]
    rob = [int(b) for b in robot]
    pos = {j: i for i, j in enumerate(seq)}
    # Steps 1-2: executed tasks in sequence order, exclusive later ones dropped (Eq. 8).
    chosen: set[int] = set()
    for j in seq:
        if exe[j] and _compatible(model, j, chosen):
            chosen.add(j)
    # Step 3: precedence (Eq. 9); ``dead`` tasks cannot be made feasible and are never re-added.
    dead: set[int] = set()
    changed = True
    while changed:
        changed = False
        for j in seq:
            if j not in chosen:
                continue
            ok = True
            for p in model.pred_and[j]:
                if p in chosen:
                    continue
                if p not in dead and _compatible(model, p, chosen):
                    chosen.add(p)
                    changed = True
                else:
                    ok = False
            ors = model.pred_or[j]
            if ok and ors and not any(p in chosen for p in ors):
                cand = sorted((p for p in ors if p not in dead and _compatible(model, p, chosen)), key=pos.__getitem__)
                if cand:
                    chosen.add(cand[0])
                    changed = True
                else:
                    ok = False
            if not ok:
                chosen.discard(j)
                dead.add(j)
                changed = True
    if not model.selective or not chosen:
        # Completion (goal) or Eq. (7): add every task that can be added, in sequence order.
        grow = True
        while grow:
            grow = False
            for j in seq:
                if j in chosen or not _compatible(model, j, chosen):
                    continue
                if all(p in chosen for p in model.pred_and[j]) and (
                        not model.pred_or[j] or any(p in chosen for p in model.pred_or[j])):
                    chosen.add(j)
                    grow = True
                    if model.selective:
                        break
            if model.selective and chosen:
                break
    # Order: topological, ties broken by the wolf's sequence (predecessors moved to the left).
    order: list[int] = []
    placed: set[int] = set()
    pending = sorted(chosen, key=pos.__getitem__)
    while pending:
        placeable = [j for j in pending if all(p in placed for p in model.pred_and[j]) and (
            not model.pred_or[j] or any(p in placed for p in model.pred_or[j]))]
        if not placeable:  # pragma: no cover - the repair above guarantees a predecessor is always chosen
            raise RuntimeError("decoder: no placeable task")
        j = placeable[0]
        if model.modules:
            # 000 Sec. V Case II: while a module is open (started, tasks of it pending), take its tasks first.
            started = model.modules_started | {model.modules[k] for k in placed}
            open_ = {model.modules[k] for k in pending if model.modules[k] in started and model.modules[k]}
            j = next((k for k in placeable if not open_ or not model.modules[k] or model.modules[k] in open_), j)
        order.append(j)
        placed.add(j)
        pending.remove(j)
    new_seq = tuple(order + [j for j in seq if j not in chosen])
    new_exe = tuple(int(j in chosen) for j in range(m))
    # Step 4: allocation (Eq. 11-14).
    plan: list[tuple[int, Worker]] = []
    new_rob = list(rob)
    for j in order:
        if not model.robot_ok(j):
            new_rob[j] = 0
        elif not model.human_ok(j):
            new_rob[j] = 1
        plan.append((j, "robot" if new_rob[j] else "human"))
    plan_t = tuple(plan)
    return Wolf(new_seq, new_exe, tuple(new_rob), plan_t, model.objectives(plan_t))


def random_wolf(model: Model, rng: np.random.Generator) -> Wolf:
    """Sec. III-C step 1 (random sequence and bits), then the repair."""
    m = model.m
    seq = rng.permutation(m)
    exe = rng.integers(0, 2, m)
    rob = rng.integers(0, 2, m)
    return decode(model, seq, exe, rob)
