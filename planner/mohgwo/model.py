"""002's HRI disassembly model: complexity, ergonomics, AND/OR graph and objectives.

Reading of 002 used here (where the paper leaves a choice open):

* **Complexity** ``C_j`` is Eq. (1): the sum of the eight Table I criteria
  (``task.complexity``: ``{shape, weight, grasp, tool, operation, force,
  accuracy, accessibility}`` -> level name). A criterion a task does not rate
  takes its lowest level, so a product with no ratings at all has
  ``C_j = 10.0`` everywhere and f2 reduces to the ergonomics term.
* Eq. (4) has a robot and a human complexity, ``C_rj`` and ``C_hj``, but Table
  I gives one score. We take ``C_hj = w_h * C_j`` and ``C_rj = w_r * C_j``
  with ``w_r = 1.5 > w_h = 1.0`` by default: the same task is harder for a
  robot than for a dexterous human, which is why 002 (after its [9]) uses
  complexity to steer allocation. ``C_rj = inf`` (Eq. 12) where the cobot may
  not do the task (``may_do``), ``C_hj = inf`` (Eq. 13) where it is
  hazardous for the human.
* **Ergonomics** ``Q_hj`` is Eq. (2): the product of the five Table II
  multipliers (``task.strain``: ``{intensity, duration, efforts, posture,
  speed}``); an unrated index is neutral (multiplier 1).
* **Profit** Eq. (3) ``sum_i b_i g_ij d_j`` is collapsed per task into
  ``task.value``: the recycling profit of what task j frees (``b_i g_ij``
  summed over the components i it yields).
* **Time** Eq. (5): working times plus ``t_c`` each time two consecutive tasks
  of the sequence change worker (``s_kj r_k h_j + s_kj h_k r_j``). Travel is
  not in the paper's model and not here; the evaluator measures it.
* **AND/OR graph**: ``task.exclusive_with`` fills the exclusive matrix E (Eq.
  16, made symmetric); ``task.after`` are AND predecessors (all must be done)
  and ``task.after_any`` OR predecessors (at least one must be done, Eq. 9
  read literally: ``d_m <= sum_j f_jm d_j``). An OR-node of the graph (a
  subassembly reachable along alternative paths) is exactly an ``after_any``.
* **Goal.** 002 is selective (Eq. 7: at least one task). In ``selective``
  mode any feasible non-empty plan is allowed. Otherwise (the default in the
  round loop) a plan must be *complete*: maximal along the alternatives it
  takes, i.e. every task it leaves out is *excluded* -- exclusive with a task
  of the plan, or blocked because an AND predecessor or all OR predecessors
  are excluded. A product without ``exclusive_with`` therefore always needs
  every task.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

from hrc_errors import UserError
from planner import rules
from planner.domain import Product, Task, Worker

# 002 Table I: disassembly complexity criteria and their level values.
COMPLEXITY_LEVELS: dict[str, dict[str, float]] = {
    "shape": {"symmetric": 0.8, "semi-symmetric": 1.2, "asymmetric": 1.4},
    "weight": {"light": 2.0, "moderate": 2.2, "heavy": 2.4},
    "grasp": {"low": 2.0, "moderate": 3.5, "high": 4.0},
    "tool": {"none": 1.0, "common": 2.0, "specialized": 3.0},
    "operation": {"low": 1.0, "moderate": 4.5, "high": 6.5},
    "force": {"low": 1.0, "moderate": 2.0, "high": 4.0},
    "accuracy": {"none": 1.2, "moderate": 2.0, "high": 5.0},
    "accessibility": {"shallow": 1.0, "moderate": 1.6, "deep": 2.0},
}
# 002 Table II: strain index multipliers.
STRAIN_LEVELS: dict[str, dict[str, float]] = {
    "intensity": {"light": 1.0, "kind-of-hard": 3.0, "hard": 6.0, "very-hard": 9.0, "near-maximal": 13.0},
    "duration": {"very-short": 0.5, "short": 1.0, "fair": 1.5, "long": 2.0, "very-long": 3.0},
    "efforts": {"very-low": 0.5, "low": 1.0, "fair": 1.5, "high": 2.0, "very-high": 3.0},
    "posture": {"very-good": 1.0, "good": 1.0, "fair": 1.5, "bad": 2.0, "very-bad": 3.0},
    "speed": {"very-slow": 1.0, "slow": 1.0, "fair": 1.0, "fast": 1.5, "very-fast": 2.0},
}
# Table wording accepted as synonyms of the canonical level names above.
_LEVEL_ALIASES: dict[str, str] = {
    "medium": "moderate", "no-tool": "none", "common-tool": "common", "specialized-tool": "specialized",
    "no-accuracy": "none", "moderate-accuracy": "moderate", "high-accuracy": "high",
    "shallow-and-broad": "shallow", "moderate-deep-and-narrow": "moderate", "very-deep-and-narrow": "deep",
    "short-duration": "short", "fair-duration": "fair", "long-duration": "long",
    "low-effort": "low", "fair-effort": "fair", "high-effort": "high",
    "good-posture": "good", "fair-posture": "fair", "bad-posture": "bad",
}
_STRAIN_ALIASES = {"medium": "fair", "moderate": "fair", "effort": "efforts", "exertion": "intensity"}
_KEY_ALIASES = {
    "component-shape": "shape", "component-weight": "weight", "grasp-difficulty": "grasp",
    "tool-requirement": "tool", "operation-complexity": "operation", "operation-force": "force",
    "positioning-accuracy": "accuracy", "fastener-accessibility": "accessibility",
    "intensity-of-exertion": "intensity", "duration-of-exertion": "duration", "efforts-per-minute": "efforts",
    "body-posture": "posture", "speed-of-work": "speed", "effort": "efforts",
}
C_MIN = sum(min(levels.values()) for levels in COMPLEXITY_LEVELS.values())


class ModelError(UserError, ValueError):
    """A task's complexity or strain rating names an unknown criterion or level."""


def _norm(s: str) -> str:
    return s.strip().lower().replace("_", "-").replace(" ", "-")


def _lookup(table: Mapping[str, Mapping[str, float]], kind: str, task: Task, key: str, level: str,
            level_aliases: Mapping[str, str]) -> tuple[str, float]:
    k = _KEY_ALIASES.get(_norm(key), _norm(key))
    if k not in table:
        raise ModelError(f"{task.id}.{kind}.{key}: unknown criterion (expected one of {', '.join(table)})")
    lv = _norm(level)
    lv = lv if lv in table[k] else level_aliases.get(lv, lv)
    if lv not in table[k]:
        raise ModelError(f"{task.id}.{kind}.{key}: unknown level {level!r} "
                         f"(expected one of {', '.join(table[k])})")
    return k, table[k][lv]


def complexity(task: Task) -> float:
    """002 Eq. (1): ``C_j`` as the sum of the eight Table I criteria (unrated -> lowest level)."""
    values = {k: min(levels.values()) for k, levels in COMPLEXITY_LEVELS.items()}
    for key, level in task.complexity.items():
        k, v = _lookup(COMPLEXITY_LEVELS, "complexity", task, key, level, _LEVEL_ALIASES)
        values[k] = v
    return float(sum(values.values()))


def ergonomics(task: Task) -> float:
    """002 Eq. (2): ``Q_hj`` as the product of the Table II multipliers (unrated -> 1)."""
    q = 1.0
    for key, level in task.strain.items():
        aliases = {**_LEVEL_ALIASES, **_STRAIN_ALIASES}
        _, v = _lookup(STRAIN_LEVELS, "strain", task, key, level, aliases)
        q *= v
    return q


def check_ratings(product: Product) -> list[str]:
    """Every rating problem of a product, one line each (empty when all levels are known)."""
    problems = []
    for t in product.tasks:
        for fn in (complexity, ergonomics):
            try:
                fn(t)
            except ModelError as exc:
                problems.append(str(exc))
    return problems


@dataclass(frozen=True)
class Model:
    """002 Eq. (3)-(17) over the tasks still open, in index form (index j <-> ``ids[j]``).

    Built by :func:`build`; ``done`` tasks are outside the model: they satisfy
    precedence and exclude their alternatives.
    """

    ids: tuple[str, ...]
    value: tuple[float, ...]
    c_r: tuple[float, ...]
    c_h: tuple[float, ...]
    q_h: tuple[float, ...]
    t_r: tuple[float, ...]
    t_h: tuple[float, ...]
    t_c: float
    excl: tuple[frozenset[int], ...]
    pred_and: tuple[tuple[int, ...], ...]
    pred_or: tuple[tuple[int, ...], ...]
    selective: bool = False
    has_alternatives: bool = False
    complexity: tuple[float, ...] = field(default=(), repr=False)
    # 000 Sec. V Case II (planner/modules.py): each open task's module when the cell finishes one module at a
    # time (empty otherwise), and the modules already started by done tasks.
    modules: tuple[str, ...] = ()
    modules_started: frozenset[str] = frozenset()

    @property
    def m(self) -> int:
        return len(self.ids)

    def robot_ok(self, j: int) -> bool:
        return math.isfinite(self.c_r[j])

    def human_ok(self, j: int) -> bool:
        return math.isfinite(self.c_h[j])

    def matrices(self) -> tuple[list[list[int]], list[list[int]]]:
        """002 Eq. (16)-(17): exclusive matrix E (``e_jm = -1``) and precedence matrix F (``f_jm = 1``).

        F holds both AND and OR immediate predecessors; which kind a row is
        comes from ``pred_and`` / ``pred_or`` (Eq. 9 as written is the OR case).
        """
        e = [[-1 if k in self.excl[j] else 0 for k in range(self.m)] for j in range(self.m)]
        f = [[0] * self.m for _ in range(self.m)]
        for mm in range(self.m):
            for j in self.pred_and[mm] + self.pred_or[mm]:
                f[j][mm] = 1
        return e, f

    def objectives(self, plan: Sequence[tuple[int, Worker]]) -> tuple[float, float, float]:
        """(f1, f2, f3) of a decoded plan: 002 Eq. (3), (4), (5)."""
        f1 = f2 = f3 = 0.0
        prev: str | None = None
        for j, w in plan:
            f1 += self.value[j]                                   # Eq. (3)
            if w == "robot":
                f2 += self.c_r[j]                                 # Eq. (4), C_rj r_j
                f3 += self.t_r[j]                                 # Eq. (5), t_rj r_j
            else:
                f2 += self.c_h[j] + self.q_h[j]                   # Eq. (4), C_hj h_j + Q_hj h_j
                f3 += self.t_h[j]
            if prev is not None and prev != w:
                f3 += self.t_c                                    # Eq. (5), s_kj (r_k h_j + h_k r_j) t_c
            prev = w
        return f1, f2, f3

    def excluded(self, chosen: Iterable[int]) -> set[int]:
        """Tasks left out of ``chosen`` that are excluded (see the module docstring)."""
        chosen = set(chosen)
        out: set[int] = set()
        changed = True
        while changed:
            changed = False
            for j in range(self.m):
                if j in chosen or j in out:
                    continue
                if (self.excl[j] & chosen) or any(p in out for p in self.pred_and[j]) or (
                        self.pred_or[j] and all(p in out for p in self.pred_or[j])):
                    out.add(j)
                    changed = True
        return out

    def violations(self, plan: Sequence[tuple[int, Worker]]) -> list[str]:
        """Independent check of 002 Eq. (6)-(15) (and completeness unless selective) for a decoded plan."""
        bad: list[str] = []
        seen: list[int] = []
        if not plan:
            bad.append("Eq. (7): no task executed")
        for j, w in plan:
            tid = self.ids[j]
            if j in seen:
                bad.append(f"Eq. (6): task {tid} executed twice")
            for k in seen:
                if k in self.excl[j]:
                    bad.append(f"Eq. (8): tasks {self.ids[k]} and {tid} are exclusive")
            for p in self.pred_and[j]:
                if p not in seen:
                    bad.append(f"Eq. (9): task {tid} before its AND predecessor {self.ids[p]}")
            if self.pred_or[j] and not any(p in seen for p in self.pred_or[j]):
                bad.append(f"Eq. (9): task {tid} before any of its OR predecessors")
            if w not in ("robot", "human"):
                bad.append(f"Eq. (14): task {tid} has no worker")
            elif w == "robot" and not self.robot_ok(j):
                bad.append(f"Eq. (12): task {tid} given to the robot")
            elif w == "human" and not self.human_ok(j):
                bad.append(f"Eq. (13): task {tid} given to the human")
            seen.append(j)
        if not self.selective:
            left = set(range(self.m)) - set(seen) - self.excluded(seen)
            if left:
                bad.append("goal: tasks left out without being excluded: " + ",".join(self.ids[j] for j in sorted(left)))
        return bad


def build(product: Product, *, done: Iterable[str] = (), selective: bool = False, transition_time: float = 2.0,
          robot_complexity_weight: float = 1.5, human_complexity_weight: float = 1.0,
          banned: Iterable[tuple[str, Worker]] = ()) -> Model:
    """The model over ``product``'s tasks not in ``done`` and not excluded by it.

    ``banned`` (task, worker) pairs are treated like ``C = inf`` unless the
    other worker may not do the task either (used after a failure).
    """
    done = set(done)
    banned = set(banned)
    cell = product.cell
    by_id = {t.id: t for t in product.tasks}
    excl_ids: dict[str, set[str]] = {t.id: set(t.exclusive_with) for t in product.tasks}
    for t in product.tasks:                                       # Eq. (16): E is symmetric
        for e in t.exclusive_with:
            excl_ids.setdefault(e, set()).add(t.id)
    has_alt = any(excl_ids.values())
    # Open tasks: not done, not exclusive with a done task, and not blocked by an excluded predecessor.
    gone = rules.unreachable(product, done)
    open_ids = [t.id for t in product.tasks if t.id not in done and t.id not in gone]
    index = {tid: j for j, tid in enumerate(open_ids)}
    tasks = [by_id[tid] for tid in open_ids]
    cs = [complexity(t) for t in tasks]
    c_r, c_h = [], []
    for t, c in zip(tasks, cs, strict=True):
        r_ok, h_ok = rules.may_do("robot", t, cell), rules.may_do("human", t, cell)
        if r_ok and h_ok and (t.id, "robot") in banned:
            r_ok = False
        elif r_ok and h_ok and (t.id, "human") in banned:
            h_ok = False
        c_r.append(robot_complexity_weight * c if r_ok else math.inf)
        c_h.append(human_complexity_weight * c if h_ok else math.inf)
    pred_and = tuple(tuple(index[p] for p in t.after if p not in done) for t in tasks)
    pred_or = tuple(() if any(p in done for p in t.after_any) else tuple(index[p] for p in t.after_any if p in index)
                    for t in tasks)
    return Model(
        ids=tuple(open_ids),
        value=tuple(t.value for t in tasks),
        c_r=tuple(c_r),
        c_h=tuple(c_h),
        q_h=tuple(ergonomics(t) for t in tasks),
        t_r=tuple(t.robot_time for t in tasks),
        t_h=tuple(t.human_time for t in tasks),
        t_c=float(transition_time),
        excl=tuple(frozenset(index[e] for e in excl_ids[t.id] if e in index) for t in tasks),
        pred_and=pred_and,
        pred_or=pred_or,
        selective=selective,
        has_alternatives=has_alt,
        complexity=tuple(cs),
        modules=tuple(t.module for t in tasks) if cell.finish_modules else (),
        modules_started=frozenset(by_id[d].module for d in done if d in by_id and by_id[d].module)
        if cell.finish_modules else frozenset(),
    )


def excluded_ids(product: Product, done: Iterable[str]) -> set[str]:
    """Tasks of ``product`` excluded by ``done`` (exclusive with a done task, or blocked through one)."""
    m = build(product, selective=True)
    idx = {tid: j for j, tid in enumerate(m.ids)}
    return {m.ids[j] for j in m.excluded(idx[t] for t in done if t in idx)}


def goal_reached(product: Product, done: Iterable[str]) -> bool:
    """The product's goal from its AND/OR graph: every task is done or excluded by what is done."""
    done = set(done)
    return set(product.ids) <= done | excluded_ids(product, done)


def restrict(product: Product, keep: Iterable[str]) -> Product:
    """The product as a plan disassembles it: only ``keep`` tasks, references to the others dropped.

    Used to execute a selective or AND/OR plan in a round loop that ends when
    no task is left (the kinematic evaluator): the excluded alternatives are
    simply not part of the product any more.
    """
    keep = set(keep)
    tasks = tuple(
        replace(t, after=tuple(a for a in t.after if a in keep), after_any=tuple(a for a in t.after_any if a in keep),
                exclusive_with=tuple(e for e in t.exclusive_with if e in keep))
        for t in product.tasks if t.id in keep)
    return Product(product.name, tasks, product.cell, product.description, product.directions)
