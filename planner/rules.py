"""The cell's rule book: every rule written once, called by the evaluator, the twin and every planner.

For a cell state, a worker and a task this module answers

* **may this worker start this task now?** -- :func:`admission` (one
  assignment) and :func:`admit` (a whole decision, in order). The checks, in
  the order they are reported:

  ============================  =====================================================
  kind                          rule
  ============================  =====================================================
  ``not_in_pool``               unknown id, done, under way, or twice in one decision
  ``worker_busy``               the worker is working, or has a task in this decision
  ``blocked``                   this (task, worker) pairing failed ``cap`` times
  ``hazardous_to_human``        a hazardous task to the human (000 Eq. 6)
  ``rusted_to_robot``           a rusted screw to the cobot (001 Sec. 3.1.1), unless the
                                cell allows it (``cobot_may_remove_rusted``)
  ``ability``                   a task the cobot cannot do for another reason (``robot_able``)
  ``out_of_range``              a task outside the cobot's working range (001 Sec. 3.1,
                                constraint 2; Fig. 1: an annulus around its base)
  ``alternative``               an AND/OR alternative is done *or under way* (002 Eq. 16)
  ``precedence``                an AND predecessor (000 Eq. 7) or every OR predecessor
                                (002 Eq. 9) is not done
  ``module``                    another module is started and unfinished, in a cell that
                                finishes one module at a time (000 Sec. V Case II;
                                ``finish_modules``, :mod:`planner.modules`)
  ``sequential``                a second worker would work in a sequential cell (000 Sec. II-3)
  ============================  =====================================================

* **which safety range is in force between the two workers?** --
  :func:`safety_range` (001 Eq. 1 and Sec. 3.1.2: SR2 whenever the human works
  on, or heads to, a rusted screw, whichever worker is being admitted; SR1
  otherwise) and the separation check :func:`separated` / :func:`clear_of`
  (001 Sec. 3.2, constraint 1), also judged after the fact over a timeline by
  :func:`separation_breaches` (kind ``separation``).

* **is a robot contact too fast for the body region it touches?** -- :func:`planner.contact.check_contact`
  (kind ``contact``: ISO/TS 15066 Annex A, Formula A.6 with Tables A.2 and A.3).

* **does a robot attempt fail?** -- :func:`draw_failure`, the hidden truth of
  003 Sec. 4.4, with one documented draw order.

A violation is a typed value, :class:`Violation`, whose ``kind`` is a
:class:`ViolationKind`; nothing downstream parses its ``detail`` text.

The evaluator and the planners ask these questions tens of thousands of times
per optimisation, so each product gets its rules once as bit-mask tables
(:class:`RuleTables`, :func:`tables`): built from the functions here, read by
them, the same answers in the same order (``tests/planner/test_rule_tables.py``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from planner.domain import Assignment, CellSpec, CellState, Product, Task
from planner.modules import module_allows, module_allows_mask, module_masks


class ViolationKind(StrEnum):
    """What rule an assignment or a run broke (the table in the module docstring)."""

    NOT_IN_POOL = "not_in_pool"
    WORKER_BUSY = "worker_busy"
    BLOCKED = "blocked"
    ALTERNATIVE = "alternative"
    PRECEDENCE = "precedence"
    MODULE = "module"
    HAZARDOUS_TO_HUMAN = "hazardous_to_human"
    RUSTED_TO_ROBOT = "rusted_to_robot"
    ABILITY = "ability"
    OUT_OF_RANGE = "out_of_range"
    SEQUENTIAL = "sequential"
    # Both workers working closer than the human's safety range (001 Sec. 3.2, constraint 1).
    SEPARATION = "separation"
    # The twin's speed-and-separation monitor saw the robot move inside the protective distance or the
    # safety range (ISO/TS 15066 clause 5.5.4; twin.core.components.safety). Only a co-simulation can measure it.
    SSM = "ssm"
    # A robot link met a body region of the operator faster than ISO/TS 15066 Annex A permits for it
    # (clause 5.5.5, power and force limiting; planner.contact). Measured by the co-simulation.
    CONTACT = "contact"


# Kinds that put the human at risk or give the cobot a job it cannot do: a safe planner never causes them.
UNSAFE_KINDS = frozenset({ViolationKind.HAZARDOUS_TO_HUMAN, ViolationKind.RUSTED_TO_ROBOT})
# Kinds of a planner that ignores the rule book; none of them may occur for a conforming planner.
RULE_KINDS = frozenset({
    ViolationKind.PRECEDENCE, ViolationKind.MODULE, ViolationKind.ALTERNATIVE, ViolationKind.ABILITY, ViolationKind.OUT_OF_RANGE,
    ViolationKind.HAZARDOUS_TO_HUMAN, ViolationKind.RUSTED_TO_ROBOT,
})


@dataclass(frozen=True, slots=True)
class Violation:
    """One broken rule: what kind, which task and worker, when (simulated seconds), and a sentence for people."""

    kind: ViolationKind
    t: float
    task: str | None = None
    worker: str | None = None
    detail: str = ""

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "t_s": round(float(self.t), 6), "task": self.task, "worker": self.worker,
                "detail": self.detail}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Violation:
        return cls(ViolationKind(d["kind"]), float(d.get("t_s", 0.0)), d.get("task"), d.get("worker"),
                   str(d.get("detail", "")))


def count_by_kind(violations: Iterable[Violation | Mapping[str, Any]]) -> dict[str, int]:
    """``{kind: n}`` for every kind that occurred, in the enum's order (JSON records or typed values)."""
    seen: dict[str, int] = {}
    for v in violations:
        k = v.kind.value if isinstance(v, Violation) else str(v["kind"])
        seen[k] = seen.get(k, 0) + 1
    order = [k.value for k in ViolationKind]
    return {k: seen[k] for k in sorted(seen, key=lambda k: order.index(k) if k in order else len(order))}


# -- precedence and AND/OR alternatives --------------------------------------------------------------------------

def exclusive(a: Task, b: Task) -> bool:
    """AND/OR alternatives (002 Eq. 16): doing one rules the other out. Symmetric."""
    return b.id in a.exclusive_with or a.id in b.exclusive_with


def precedence_met(task: Task, done: Iterable[str]) -> bool:
    """AND precedence ``after`` (000 Eq. 7) and OR precedence ``after_any`` (002 Eq. 9)."""
    done = done if isinstance(done, (set, frozenset)) else set(done)
    if not all(a in done for a in task.after):
        return False
    return not task.after_any or any(a in done for a in task.after_any)


def unreachable(product: Product, done: Iterable[str]) -> frozenset[str]:
    """Tasks that can no longer be done once ``done`` is: an alternative of a done task (002 Eq. 16),
    or blocked because an AND predecessor, or every OR predecessor, is itself unreachable.

    Pass the tasks under way too (``done | in_progress``) to rule out the alternatives of a task that has
    started: both alternatives of a pair are never started.
    """
    if not product.has_alternatives:
        return frozenset()
    done = _collection(done)
    tab = tables(product)
    going = tab.mask(done) if tab is not None else None
    if going is not None and not going & ~tab.product_mask:
        return tab.id_set(tab.unreachable(going))
    done = set(done)
    out = {t.id for t in product.tasks if t.id not in done and any(exclusive(t, product.task(d)) for d in done)}
    if not out:
        return frozenset()
    return _close_over_dependents(product, out, done)


def _close_over_dependents(product: Product, out: set[str], done: set[str]) -> frozenset[str]:
    tab = tables(product)
    if tab is not None:
        # Ids without a bit drag nothing along: no task of the product names them.
        start = tab.known_mask(out)
        return frozenset(out) | tab.id_set(tab.close(start, tab.known_mask(done)) & ~start)
    changed = True
    while changed:
        changed = False
        for t in product.tasks:
            if t.id in out or t.id in done:
                continue
            if any(a in out for a in t.after) or (t.after_any and all(a in out for a in t.after_any)):
                out.add(t.id)
                changed = True
    return frozenset(out)


def available(product: Product, done: Iterable[str], remaining: Iterable[str],
              in_progress: Iterable[str] = ()) -> list[Task]:
    """Tasks of ``remaining`` whose precedence is met (000 Eq. 7, 002 Eq. 9), whose AND/OR alternatives
    are neither done nor under way (002 Eq. 16) and, in a cell with ``finish_modules``, whose module may
    start (000 Sec. V Case II, :func:`planner.modules.module_allows` on the tasks done or under way)."""
    done = frozenset(done)
    in_progress = _collection(in_progress)
    tab = tables(product)
    if tab is not None:
        idx = tab.available(done, remaining, in_progress)
        if idx is not None:
            tasks = product.tasks
            return [tasks[i] for i in idx]
    gone = unreachable(product, done | frozenset(in_progress))
    out = [t for t in (product.task(tid) for tid in remaining) if t.id not in gone and precedence_met(t, done)]
    if product.cell.finish_modules:
        taken = done | frozenset(in_progress)
        out = [t for t in out if module_allows(t, product, taken)]
    return out


def available_now(product: Product, state: CellState) -> list[Task]:
    """:func:`available` for a planner's round: the state's done, remaining and in-progress tasks."""
    return available(product, state.done, state.remaining, state.in_progress)


# -- abilities -----------------------------------------------------------------------------------------------------

def in_working_range(task: Task, cell: CellSpec) -> bool:
    """001 Sec. 3.1 constraint 2, Fig. 1: the cobot reaches an annulus around its base (radius in the table plane)."""
    r = math.hypot(task.position[0] - cell.robot_base[0], task.position[1] - cell.robot_base[1])
    lo, hi = cell.working_range
    return lo - 1e-9 <= r <= hi + 1e-9


def ability_problem(worker: str, task: Task, cell: CellSpec) -> ViolationKind | None:
    """Why ``worker`` may never do ``task`` in this cell, or None when it may."""
    if worker == "human":
        return ViolationKind.HAZARDOUS_TO_HUMAN if task.hazardous else None    # 000 Eq. (6)
    if task.rusted and task.kind == "screw" and not cell.cobot_may_remove_rusted:
        return ViolationKind.RUSTED_TO_ROBOT                                   # 001 Sec. 3.1.1
    if not task.robot_able:
        return ViolationKind.ABILITY
    if not in_working_range(task, cell):
        return ViolationKind.OUT_OF_RANGE                                      # 001 Sec. 3.1, Fig. 1
    return None


def may_do(worker: str, task: Task, cell: CellSpec) -> bool:
    """``worker`` may ever do ``task`` (hazard, rust, ability, working range)."""
    return ability_problem(worker, task, cell) is None


def human_may_do(task: Task) -> bool:
    return ability_problem("human", task, CellSpec()) is None


def robot_may_do(task: Task, cell: CellSpec) -> bool:
    return ability_problem("robot", task, cell) is None


# -- the same rules as bit-mask tables, built once per product ----------------------------------------------------

class RuleTables:
    """A product's rules in the bit-mask form of a search (bit i is ``product.tasks[i]``), for the hot loops.

    Every entry is built from the rules above (:func:`exclusive`, :func:`ability_problem`,
    :func:`planner.modules.module_masks`), so no rule is written twice: the tables only say, per task, which
    bits a rule looks at. An id the product's tasks name but that is not one of its tasks (an ``after`` of
    another product) gets a bit above the product's, so precedence on it behaves as on the id sets. A set
    with an id outside :attr:`bit` has no mask (:meth:`mask` is None) and the caller takes the rule on ids.
    Get them with :func:`tables`; ``tests/planner/test_rule_tables.py`` holds them against the rules on ids.
    """

    __slots__ = ("n", "ids", "index", "bit", "product_mask", "after", "after_any", "exclusive", "module", "module_masks",
                 "ability", "has_alternatives", "finish_modules", "_dependents", "_memo")

    def __init__(self, product: Product) -> None:
        tasks = product.tasks
        self.n = len(tasks)
        self.ids = tuple(t.id for t in tasks)
        self.index: Mapping[str, int] = dict(product._index)
        bit = {t.id: 1 << i for i, t in enumerate(tasks)}
        for t in tasks:
            for a in (*t.after, *t.after_any):
                bit.setdefault(a, 1 << len(bit))
        self.bit: Mapping[str, int] = bit
        self.product_mask = (1 << self.n) - 1

        def bits(ids: Iterable[str]) -> int:
            m = 0
            for a in ids:
                m |= bit[a]
            return m

        self.after = tuple(bits(t.after) for t in tasks)             # 000 Eq. (7)
        self.after_any = tuple(bits(t.after_any) for t in tasks)     # 002 Eq. (9); 0: no OR precedence
        self.exclusive = tuple(sum(1 << j for j, o in enumerate(tasks) if exclusive(t, o)) for t in tasks)  # 002 Eq. (16)
        own, masks = module_masks(product)                           # 000 Sec. V Case II
        self.module = tuple(own)
        self.module_masks = tuple(masks)
        self.ability = {w: tuple(ability_problem(w, t, product.cell) for t in tasks) for w in ("human", "robot")}
        self.has_alternatives = product.has_alternatives
        self.finish_modules = product.cell.finish_modules
        # Tasks that hang on others (the only ones an unreachable or blocked task can drag along).
        self._dependents = tuple((1 << i, self.after[i], self.after_any[i]) for i in range(self.n)
                                 if self.after[i] or self.after_any[i])
        self._memo: dict[tuple, tuple[int, ...]] = {}

    def mask(self, ids: Iterable[str]) -> int | None:
        """The bits of ``ids``, or None when one of them has no bit."""
        bit = self.bit
        m = 0
        for a in ids:
            b = bit.get(a)
            if b is None:
                return None
            m |= b
        return m

    def known_mask(self, ids: Iterable[str]) -> int:
        """The bits of those ``ids`` that have one (the rest cannot touch a rule of this product)."""
        bit = self.bit
        m = 0
        for a in ids:
            m |= bit.get(a, 0)
        return m

    def id_set(self, m: int) -> frozenset[str]:
        """The product's task ids of the bits in ``m``."""
        return frozenset(tid for i, tid in enumerate(self.ids) if m >> i & 1)

    def precedence_met(self, i: int, done: int) -> bool:
        """:func:`precedence_met` for task ``i`` on the bits of the done tasks."""
        any_ = self.after_any[i]
        return not self.after[i] & ~done and (not any_ or bool(any_ & done))

    def close(self, out: int, done: int) -> int:
        """``_close_over_dependents`` on bits: add every task not done whose AND predecessor, or every OR
        predecessor, is in ``out`` (the least fixed point, so the scan order does not matter)."""
        changed = True
        while changed:
            changed = False
            for b, after, after_any in self._dependents:
                if (out | done) & b:
                    continue
                if after & out or (after_any and not after_any & ~out):
                    out |= b
                    changed = True
        return out

    def unreachable(self, going: int) -> int:
        """:func:`unreachable` on bits; ``going`` holds product tasks only (bits below ``n``)."""
        if not self.has_alternatives:
            return 0
        out = 0
        for i, ex in enumerate(self.exclusive):
            if ex & going and not going >> i & 1:
                out |= 1 << i
        return self.close(out, going) if out else 0

    def module_ok(self, taken: int) -> dict[int, bool]:
        """:func:`planner.modules.module_allows_mask` for each module once: may its tasks start with ``taken``
        done or under way (000 Sec. V Case II)."""
        return {own: module_allows_mask(own, self.module_masks, taken) for own in self.module_masks}

    def available(self, done: Iterable[str], remaining: Iterable[str],
                  in_progress: Iterable[str]) -> Sequence[int] | None:
        """:func:`available` as task indices, or None (before ``remaining`` is read) when an id has no bit,
        or an alternative's rule would look up a task the product lacks.

        A pure function of the three sets, so it is memoised on them when they are frozen (a round asks it
        for each free worker; episodes of one product meet the same states again)."""
        key = (done, remaining, in_progress)
        if type(done) is frozenset and type(remaining) is tuple and type(in_progress) in (tuple, frozenset):
            hit = self._memo.get(key)
            if hit is None:
                hit = self._available(done, remaining, in_progress)
                if hit is None:
                    return None
                if len(self._memo) >= MEMO_SIZE:
                    self._memo.clear()
                self._memo[key] = hit
            return hit
        return self._available(done, remaining, in_progress)

    def _available(self, done: Iterable[str], remaining: Iterable[str],
                   in_progress: Iterable[str]) -> tuple[int, ...] | None:
        d = self.mask(done)
        g = self.mask(in_progress)
        if d is None or g is None:
            return None
        going = d | g
        if self.has_alternatives and going & ~self.product_mask:
            return None
        gone = self.unreachable(going)
        index = self.index
        met = self.precedence_met
        out = []
        for tid in remaining:
            i = index[tid]                                           # a KeyError, as Product.task raises
            if not gone >> i & 1 and met(i, d):
                out.append(i)
        if self.finish_modules and out:
            ok = self.module_ok(going)
            module = self.module
            out = [i for i in out if not module[i] or ok[module[i]]]
        return tuple(out)


# Memoised :meth:`RuleTables.available` answers per product.
MEMO_SIZE = 8192

_TABLES: dict[int, tuple[Product, RuleTables | None]] = {}
_TABLES_MAX = 64


def tables(product: Product) -> RuleTables | None:
    """The product's :class:`RuleTables`, built at its first use (None for a product with two tasks of one id,
    where the rules on ids stay in charge). The cache holds the product, so its ``id`` is not reused."""
    hit = _TABLES.get(id(product))
    if hit is not None and hit[0] is product:
        return hit[1]
    tab = RuleTables(product) if len(product._index) == len(product.tasks) else None
    if len(_TABLES) >= _TABLES_MAX:
        _TABLES.clear()
    _TABLES[id(product)] = (product, tab)
    return tab


def _collection(ids: Iterable[str]) -> Iterable[str]:
    """``ids`` as something that can be read twice (a one-shot iterator becomes a tuple)."""
    return ids if isinstance(ids, (tuple, list, set, frozenset, dict)) else tuple(ids)


# -- safety range and separation -------------------------------------------------------------------------------------

def safety_range(cell: CellSpec, human_task: Task | None) -> float:
    """The human's safety range in force (001 Eq. 1, Sec. 3.1.2): SR2 = k_s * SR1 whenever the human works
    on, or heads to, a rusted screw; SR1 otherwise (and while the human has no task).

    It is the *human's* task that decides, whichever worker is being admitted: a free human picking a
    rusted screw beside the busy robot is checked against SR2, as is a free robot picking a task beside
    a human on a rusted screw.
    """
    return cell.sr2 if human_task is not None and human_task.rusted else cell.sr1


def separated(cell: CellSpec, task: Task, worker: str, other_task: Task, other_worker: str) -> bool:
    """001 Sec. 3.2 constraint 1: two workers' task points are farther apart than the human's safety range
    (strictly, as the paper writes it and as stackelberg-v1's game matrix judges it)."""
    if worker == other_worker:
        return True
    human_task = task if worker == "human" else other_task
    return math.dist(task.position, other_task.position) > safety_range(cell, human_task)


def occupied(product: Product, state: CellState) -> list[tuple[str, Task]]:
    """(worker, task) of every busy worker: where it works or is heading."""
    return [(w, product.task(ws.task)) for w, ws in state.workers.items()
            if ws.busy and ws.task is not None and ws.task in product._index]


def clear_of(product: Product, worker: str, task: Task, others: Iterable[tuple[str, Task]]) -> bool:
    """``task`` for ``worker`` keeps the safety range (:func:`separated`) from every other worker's task.

    In a sequential cell nobody works at the same time, so every task is clear.
    """
    if product.cell.mode == "sequential":
        return True
    return all(separated(product.cell, task, worker, t, w) for w, t in others)


def separation_breaches(product: Product, spans: Iterable[tuple[str, str, float, float]]) -> list[Violation]:
    """Pairs of human and robot spans ``(task, worker, t0, t1)`` that overlap in time at task points closer
    than the safety range in force (001 Sec. 3.2 constraint 1, Eq. 1), one violation per pair.

    A span runs from the dispatch (the worker heads to the task) to the end of the work, as the rule
    says "works on, or heads to"; the twin judges the same pairs online (:func:`separation_at_start`).
    """
    spans = list(spans)
    hs = [s for s in spans if s[1] == "human"]
    rs = [s for s in spans if s[1] == "robot"]
    cell = product.cell
    out = []
    for h_task, _, h0, h1 in hs:
        th = product.task(h_task)
        sr = safety_range(cell, th)
        for r_task, _, r0, r1 in rs:
            # min(h1, r1) > max(h0, r0) + 1e-9: the spans overlap (written out, it is the inner loop of a run)
            if (r1 if r1 < h1 else h1) > (r0 if r0 > h0 else h0) + 1e-9:
                tr = product.task(r_task)
                if not separated(cell, th, "human", tr, "robot"):
                    d = math.dist(th.position, tr.position)
                    out.append(Violation(ViolationKind.SEPARATION, max(h0, r0), h_task, "human",
                                         f"working {d:.3f} m from the robot at {r_task}, safety range {sr:.2f} m"))
    out.sort(key=lambda v: v.t)
    return out


def separation_at_start(product: Product, state: CellState, assignments: Sequence[Assignment]) -> list[Violation]:
    """The separation breaches that admitted ``assignments`` open at ``state.t``: each against the busy
    workers' tasks and the assignments before it (the online form of :func:`separation_breaches`)."""
    others = occupied(product, state)
    out = []
    for a in assignments:
        task = product.task(a.task)
        for w, t in others:
            if product.cell.mode != "sequential" and not separated(product.cell, task, a.worker, t, w):
                human_task, robot_task = (task, t) if a.worker == "human" else (t, task)
                d = math.dist(task.position, t.position)
                out.append(Violation(ViolationKind.SEPARATION, state.t, human_task.id, "human",
                                     f"working {d:.3f} m from the robot at {robot_task.id}, safety range "
                                     f"{safety_range(product.cell, human_task):.2f} m"))
        others.append((a.worker, task))
    return out


# -- admission ---------------------------------------------------------------------------------------------------------

def admission(product: Product, state: CellState, worker: str, task_id: str, *,
              taken: Sequence[Assignment] = (), blocked: Iterable[tuple[str, str]] = ()) -> Violation | None:
    """May ``worker`` start ``task_id`` now? None, or the first rule it breaks (module docstring table).

    ``taken`` are assignments already admitted in the same decision: their tasks count as under way and
    their workers as busy. ``blocked`` are (task, worker) pairings that failed too often.
    """
    t = state.t
    cell = product.cell

    def v(kind: ViolationKind, detail: str) -> Violation:
        return Violation(kind, t, task_id, worker, detail)

    i = product._index.get(task_id)
    if i is None:
        return v(ViolationKind.NOT_IN_POOL, f"unknown task {task_id!r}")
    if worker not in state.workers:
        return v(ViolationKind.WORKER_BUSY, f"unknown worker {worker!r}")
    if state.workers[worker].busy or (taken and any(a.worker == worker for a in taken)):
        return v(ViolationKind.WORKER_BUSY, f"{worker} is not free")
    if task_id not in state.remaining or (taken and any(a.task == task_id for a in taken)):
        where = "done" if task_id in state.done else "under way" if (
            task_id in state.in_progress or any(a.task == task_id for a in taken)) else "not in the pool"
        return v(ViolationKind.NOT_IN_POOL, f"task is {where}")
    if (task_id, worker) in _as_set(blocked):
        return v(ViolationKind.BLOCKED, f"{task_id} -> {worker} failed too often")
    task = product.tasks[i]
    tab = tables(product)
    problem = tab.ability[worker][i] if tab is not None and worker in tab.ability else ability_problem(worker, task, cell)
    if problem is not None:
        return v(problem, _ABILITY_TEXT[problem])
    if product.has_alternatives:
        going = [*state.done, *state.in_progress, *(a.task for a in taken)]
        m = tab.mask(going) if tab is not None else None
        # The tables say whether there is a clash; the scan below names the first one, as the text says.
        if m is None or m & ~tab.product_mask or tab.exclusive[i] & m:
            clash = next((x for x in going if exclusive(task, product.task(x))), None)
            if clash is not None:
                state_of = "done" if clash in state.done else "under way"
                return v(ViolationKind.ALTERNATIVE, f"alternative {clash} is {state_of} (002 Eq. 16)")
    if (tab is None or tab.after[i] or tab.after_any[i]) and not precedence_met(task, state.done):
        missing = [p for p in task.after if p not in state.done] or [" or ".join(task.after_any)]
        return v(ViolationKind.PRECEDENCE, "precedence: " + ", ".join(missing) + " not done (000 Eq. 7, 002 Eq. 9)")
    if cell.finish_modules and not _module_allows(tab, task, i, product, state, taken):
        return v(ViolationKind.MODULE, f"another module is unfinished; {task.module!r} must wait "
                                       "(000 Sec. V Case II)")
    if cell.mode == "sequential":
        other_busy = any(ws.busy for w, ws in state.workers.items() if w != worker)
        if other_busy or taken:
            return v(ViolationKind.SEQUENTIAL, "another worker is working in a sequential cell (000 Sec. II-3)")
    return None


def _module_allows(tab: RuleTables | None, task: Task, i: int, product: Product, state: CellState,
                   taken: Sequence[Assignment]) -> bool:
    """:func:`planner.modules.module_allows` on the tasks done, under way and taken in this decision."""
    going = (*state.done, *state.in_progress, *(a.task for a in taken))
    if tab is None:
        return module_allows(task, product, going)
    return module_allows_mask(tab.module[i], tab.module_masks, tab.known_mask(going))


def _as_set(pairs: Iterable[Any]) -> set | frozenset:
    return pairs if isinstance(pairs, (set, frozenset)) else set(pairs)


_ABILITY_TEXT = {
    ViolationKind.HAZARDOUS_TO_HUMAN: "hazardous task for the human (000 Eq. 6)",
    ViolationKind.RUSTED_TO_ROBOT: "rusted screw for the cobot (001 Sec. 3.1.1)",
    ViolationKind.ABILITY: "task the cobot cannot do (robot_able = false)",
    ViolationKind.OUT_OF_RANGE: "outside the cobot's working range (001 Sec. 3.1, Fig. 1)",
}


def admit(product: Product, state: CellState, assignments: Iterable[Assignment], *,
          blocked: Iterable[tuple[str, str]] = ()) -> tuple[list[Assignment], list[Violation]]:
    """Split a decision into the assignments that start now and the violations of the others, in order.

    The evaluator and the twin both call this, so a decision is cut the same way in both engines (a
    second assignment in a sequential cell is a ``sequential`` violation in each).
    """
    blocked = _as_set(blocked)
    ok: list[Assignment] = []
    bad: list[Violation] = []
    for a in assignments:
        problem = admission(product, state, a.worker, a.task, taken=ok, blocked=blocked)
        if problem is None:
            ok.append(a)
        else:
            bad.append(problem)
    return ok, bad


def may_start(product: Product, state: CellState, worker: str, task: Task, *,
              taken: Sequence[Assignment] = ()) -> bool:
    """:func:`admission` as a yes/no, for planners filtering their options (``state.blocked`` applies)."""
    return admission(product, state, worker, task.id, taken=taken, blocked=state.blocked) is None


def startable(product: Product, state: CellState, worker: str, *,
              taken: Sequence[Assignment] = ()) -> list[Task]:
    """The tasks ``worker`` may start now, in product order (:func:`admission` without the worker check).

    Precedence, alternatives (done or under way, or taken in this decision), abilities, working range and
    blocked pairings apply; whether the worker is free and the sequential rule are the caller's business.
    """
    taken_ids = {a.task for a in taken}
    going = frozenset(state.in_progress) | taken_ids if taken_ids else state.in_progress
    blocked = _as_set(state.blocked)
    tab = tables(product)
    if tab is not None and worker in tab.ability:
        idx = tab.available(state.done, state.remaining, going)
        if idx is not None:
            able, tasks, ids = tab.ability[worker], product.tasks, tab.ids
            return [tasks[i] for i in idx
                    if able[i] is None and ids[i] not in taken_ids and (ids[i], worker) not in blocked]
    return [t for t in available(product, state.done, state.remaining, going)
            if t.id not in taken_ids and (t.id, worker) not in blocked and may_do(worker, t, product.cell)]


def nothing_left(product: Product, remaining: Iterable[str], done: Iterable[str], *,
                 excluded: Iterable[str] = (), blocked_tasks: Iterable[str] = ()) -> bool:
    """No task left that may still be done: only AND/OR alternatives ruled out (002 Eq. 16), tasks a
    selective planner excluded (002: a plan need not do every task), tasks blocked after repeated failures,
    and what depends on those, remain."""
    remaining, done = _collection(remaining), _collection(done)
    excluded, blocked_tasks = _collection(excluded), _collection(blocked_tasks)
    if not remaining:
        return True
    if not (product.has_alternatives or excluded or blocked_tasks):
        return False  # nothing is ruled out, and a task is left
    tab = tables(product)
    if tab is not None:
        left, d, ex, bl = tab.mask(remaining), tab.mask(done), tab.mask(excluded), tab.mask(blocked_tasks)
        if left is not None and d is not None and ex is not None and bl is not None \
                and not (tab.has_alternatives and d & ~tab.product_mask):
            gone = ex | tab.unreachable(d)
            if bl:
                gone |= tab.close(bl, d)
            return not left & ~gone
    left = set(remaining)
    if not left:
        return True
    done = set(done)
    gone = set(unreachable(product, done)) | set(excluded)
    blocked_tasks = set(blocked_tasks)
    if blocked_tasks:
        gone |= _close_over_dependents(product, set(blocked_tasks), done)
    return not (left - gone)


def blocked_closure(product: Product, blocked_tasks: Iterable[str], done: Iterable[str]) -> frozenset[str]:
    """Blocked tasks and every task that can no longer start because of them."""
    b = set(blocked_tasks)
    return _close_over_dependents(product, b, set(done)) if b else frozenset()


# -- the hidden truth of a robot attempt -----------------------------------------------------------------------------

def draw_failure(task: Task, rng: np.random.Generator) -> tuple[bool, float]:
    """003 Sec. 4.4: does this robot attempt on ``task`` fail? Returns ``(failed, p)``.

    Draw order, from the caller's generator: first ``p ~ U(lo, hi)`` over the task's ``chance_of_failure``
    range, then ``u ~ U(0, 1)``; the attempt fails when ``u < p``. A task without a range consumes no
    draw and never fails.
    """
    if task.chance_of_failure is None:
        return False, 0.0
    lo, hi = task.chance_of_failure
    p = float(rng.uniform(lo, hi))
    return bool(rng.random() < p), p


__all__ = [
    "DEFAULT_FAILURE_CAP", "RULE_KINDS", "UNSAFE_KINDS", "FailureCap", "RuleTables", "Violation", "ViolationKind",
    "ability_problem", "admission", "admit",
    "available", "available_now", "blocked_closure", "clear_of", "count_by_kind", "draw_failure", "exclusive",
    "human_may_do", "in_working_range", "may_do", "may_start", "nothing_left", "occupied", "precedence_met",
    "robot_may_do", "safety_range", "separated", "separation_at_start", "separation_breaches", "startable", "tables",
    "unreachable",
]


# -- repeated failures -----------------------------------------------------------------------------------------------

DEFAULT_FAILURE_CAP = 3


class FailureCap:
    """Caps repeated failures of the same assignment (both engines use it, default 3 attempts).

    After ``cap`` failures of (task, worker) the pairing is blocked: :func:`admission` refuses it. When
    every worker that may do the task is blocked on it, the task itself is blocked -- given up, with
    every task that depends on it.
    """

    def __init__(self, product: Product, cap: int = DEFAULT_FAILURE_CAP):
        if cap < 1:
            raise ValueError(f"failure cap must be >= 1, got {cap}")
        self.product = product
        self.cap = int(cap)
        self.counts: dict[tuple[str, str], int] = {}
        self.pairs: set[tuple[str, str]] = set()
        self.tasks: set[str] = set()

    def failed(self, task_id: str, worker: str) -> tuple[bool, bool]:
        """Count one failure; returns (the pairing is blocked now, the task is blocked now)."""
        key = (task_id, worker)
        self.counts[key] = self.counts.get(key, 0) + 1
        if self.counts[key] < self.cap or key in self.pairs:
            return False, False
        self.pairs.add(key)
        task = self.product.task(task_id)
        able = [w for w in ("human", "robot") if may_do(w, task, self.product.cell)]
        if all((task_id, w) in self.pairs for w in able):
            self.tasks.add(task_id)
            return True, True
        return True, False
