"""Fast kinematic evaluator: the cell as the papers evaluate it.

Workers move in straight lines at their nominal speeds (001 Table 6: hand
0.10 m/s, end effector 0.05 m/s), then work for the task's time; in
``parallel`` mode they work at the same time (001), in ``sequential`` mode
strictly one after the other (000 Sec. II-3). A planner is asked for a
decision whenever a worker is free. The evaluator returns makespan T, the
safety index S of 001 Eq. (12), the timeline and every violation.

Reading of 001 Eq. (12) used here: ``S = 1/T * sum_t SR_t / D_t`` with t on
a uniform grid of ``dt`` seconds, each term weighted by ``dt`` -- the time
average of SR_t / D_t over the run, which is independent of the sampling
rate. D_t is the hand-to-tool distance, SR_t is SR2 while the human works on
a rusted screw and SR1 otherwise (001 Eq. 1).

Every rule comes from the rule book, :mod:`planner.rules`: a decision is cut
by ``rules.admit`` (the same call as the twin's), each refused assignment is
a typed ``Violation``; a separation violation is counted when the two
workers' tasks overlap in time, from dispatch (heading to it) to the end of
the work, closer than the human's safety range in force (001 Sec. 3.2
constraint 1, Eq. 1); passes on the way are reported through
``min_separation_m`` and left to the twin's speed-and-separation monitor.

Hidden truth: with ``failures=True`` a robot attempt on a task with a
``chance_of_failure`` range fails as ``rules.draw_failure`` draws it (003
Sec. 4.4); the task returns to the pool and the planner ``observe``s the
failure. After ``failure_cap`` failures of one (task, worker) the pairing is
blocked (``rules.FailureCap``), the planner observes ``TaskBlocked``, and a
task nobody may do any more ends the run as ``blocked``; a planner that
assigns nothing while the cell is idle ends it as ``deadlock``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner import rules
from planner.base import Planner, excluded_tasks
from planner.domain import (
    WORKERS,
    CellState,
    Failure,
    Product,
    TaskBlocked,
    TaskDone,
    TaskFailed,
    Vec3,
    WorkerState,
)
from planner.rules import Violation


def dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


@dataclass
class Segment:
    """One worker's activity on a task: move [t0, t1), work [t1, t2)."""

    task: str
    worker: str
    t0: float
    t1: float
    t2: float
    p0: Vec3
    p1: Vec3
    outcome: str = "done"


@dataclass
class EvalResult:
    scenario: str
    planner: str
    seed: int
    makespan_s: float
    safety_index: float
    assignments: list[dict[str, Any]]
    rounds: list[dict[str, Any]]
    violations: list[Violation]
    min_separation_m: float = math.inf
    segments: list[Segment] = field(default_factory=list)
    finished: bool = True
    # "finished", "deadlock" (the planner assigns nothing while the cell is idle, or rounds ran out)
    # or "blocked" (a task was given up after repeated failures and nothing else is left).
    end_reason: str = "finished"
    blocked: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "planner": self.planner,
            "seed": self.seed,
            "makespan_s": self.makespan_s,
            "safety_index": self.safety_index,
            "min_separation_m": self.min_separation_m,
            "finished": self.finished,
            "end_reason": self.end_reason,
            "assignments": self.assignments,
            "rounds": self.rounds,
            "violations": [v.to_json() for v in self.violations],
            "violation_counts": rules.count_by_kind(self.violations),
            "blocked": self.blocked,
        }


def evaluate(
    product: Product,
    planner: Planner,
    *,
    planner_id: str | None = None,
    seed: int = 0,
    failures: bool = False,
    dt: float = 0.05,
    max_rounds: int | None = None,
    record_latency: bool = True,
    failure_cap: int = rules.DEFAULT_FAILURE_CAP,
) -> EvalResult:
    """Run ``planner`` (already ``reset``) over ``product``; see the module docstring."""
    cell = product.cell
    # Made at the first failure draw: the same stream as one made here, without its cost in a run that draws none.
    rng: np.random.Generator | None = None
    pos: dict[str, Vec3] = {"human": cell.human_start, "robot": cell.robot_start}
    free_at = {"human": 0.0, "robot": 0.0}
    current: dict[str, Segment | None] = {"human": None, "robot": None}
    speed = {"human": cell.hand_speed, "robot": cell.ee_speed}
    remaining = list(product.ids)
    done: set[str] = set()
    failures_seen: list[Failure] = []
    segments: list[Segment] = []
    rounds: list[dict[str, Any]] = []
    violations: list[Violation] = []
    cap = rules.FailureCap(product, failure_cap)
    end_reason = "finished"
    last_human_task: str | None = None
    t = 0.0
    max_rounds = max_rounds or 20 * len(product.tasks) + 20
    n_round = 0
    sequential = cell.mode == "sequential"
    clock = time.perf_counter
    # A worker's state and the failure record change only when a task starts or ends: the frozen values of
    # one round are reused in the next until then.
    worker_state: dict[str, WorkerState | None] = {"human": None, "robot": None}
    failed_so_far: tuple[tuple[Failure, ...], frozenset[tuple[str, str]]] = ((), frozenset())
    # round(x, 6) of the run's times: a round's time is also the start of what it dispatches and the end of what
    # finished at it, and round() is a decimal conversion (0.0 is left to round() itself: it keeps the sign).
    rounded: dict[float, float] = {}

    def r6(x: float) -> float:
        v = rounded.get(x) if x else None
        if v is None:
            v = rounded[x] = round(x, 6)
        return v

    def settled() -> bool:
        return rules.nothing_left(product, remaining, done, excluded=excluded_tasks(planner), blocked_tasks=cap.tasks)

    def finish(worker: str) -> None:
        nonlocal last_human_task, failed_so_far
        seg = current[worker]
        if seg is None:
            return
        current[worker] = None
        worker_state[worker] = None
        if seg.outcome == "done":
            done.add(seg.task)
            planner.observe(TaskDone(seg.task, worker, seg.t2))  # type: ignore[arg-type]
        else:
            failures_seen.append(Failure(seg.task, worker, seg.outcome, seg.t2))  # type: ignore[arg-type]
            planner.observe(TaskFailed(seg.task, worker, seg.t2, seg.outcome))  # type: ignore[arg-type]
            pair_blocked, task_blocked = cap.failed(seg.task, worker)
            if not task_blocked:
                remaining.append(seg.task)
            if pair_blocked:
                planner.observe(TaskBlocked(seg.task, None if task_blocked else worker,  # type: ignore[arg-type]
                                            seg.t2, cap.cap, seg.outcome))
            failed_so_far = (tuple(failures_seen), frozenset(cap.pairs))
        if worker == "human":
            last_human_task = seg.task

    while remaining or current["human"] is not None or current["robot"] is not None:
        # Complete everything that ends at or before t.
        for w in WORKERS:
            if current[w] is not None and free_at[w] <= t + 1e-12:
                finish(w)
        busy = [w for w in WORKERS if current[w] is not None]
        if remaining and not busy and settled():
            break
        if not remaining:
            if busy:
                t = min([free_at[w] for w in busy])
                continue
            break
        if busy and (len(busy) == 2 or sequential):  # nobody free, or one free in a sequential cell
            t = min([free_at[w] for w in busy])
            continue
        n_round += 1
        if n_round > max_rounds:
            end_reason = "deadlock"  # no progress after max_rounds rounds
            break
        hs, rs = current["human"], current["robot"]
        wh = worker_state["human"] or WorkerState(
            hs is not None, pos["human"] if hs is None else hs.p1, None if hs is None else hs.task, free_at["human"])
        wr = worker_state["robot"] or WorkerState(
            rs is not None, pos["robot"] if rs is None else rs.p1, None if rs is None else rs.task, free_at["robot"])
        worker_state["human"], worker_state["robot"] = wh, wr
        state = CellState(
            t=t,
            done=frozenset(done),
            remaining=tuple(remaining),
            workers={"human": wh, "robot": wr},
            failures=failed_so_far[0],
            round=n_round,
            last_human_task=last_human_task,
            in_progress=(() if hs is None else (hs.task,)) + (() if rs is None else (rs.task,)),
            blocked=failed_so_far[1],
        )
        if record_latency:
            t_wall = clock()
            decision = planner.decide(state)
            latency_ms = (clock() - t_wall) * 1e3
        else:
            decision = planner.decide(state)
            latency_ms = 0.0
        rounds.append({
            "round": n_round,
            "t_s": r6(t),
            "decision": [{"task": a.task, "worker": a.worker} for a in decision.assignments],
            "preview": [{"task": a.task, "worker": a.worker} for a in decision.preview],
            "cost": decision.cost,
            "latency_ms": latency_ms,
            "predicted_human": list(decision.predicted_human) if decision.predicted_human else None,
        })
        dispatched, bad = rules.admit(product, state, decision.assignments, blocked=cap.pairs)
        violations.extend(bad)
        for a in dispatched:
            task = product.task(a.task)
            w = a.worker
            remaining.remove(task.id)
            start = pos[w]
            t1 = t + dist(start, task.position) / speed[w]
            work = task.human_time if w == "human" else task.robot_time
            outcome = "done"
            if failures and w == "robot":
                if rng is None:
                    rng = np.random.default_rng(seed)
                if rules.draw_failure(task, rng)[0]:
                    outcome = "failed"
            seg = Segment(task.id, w, t, t1, t1 + work, start, task.position, outcome)
            segments.append(seg)
            current[w] = seg
            worker_state[w] = None
            free_at[w] = seg.t2
            pos[w] = task.position
        if not dispatched:
            if not busy:
                end_reason = "deadlock"  # the planner assigned nothing while the cell is idle
                break
            t = min([free_at[w] for w in busy])

    makespan = max((s.t2 for s in segments), default=0.0)
    s_index, min_sep = _safety(product, segments, makespan, dt)
    # 001 Sec. 3.2 constraint 1 from each dispatch (heading to the task) to the end of the work, as the twin
    # judges it; passes on the way are left to the twin's speed-and-separation monitor.
    violations.extend(rules.separation_breaches(product, [(s.task, s.worker, s.t0, s.t2) for s in segments]))
    finished = (not remaining or settled()) and current["human"] is None and current["robot"] is None
    if finished and cap.tasks:
        finished, end_reason = False, "blocked"
    elif not finished and end_reason == "finished":
        end_reason = "deadlock"
    assignments = [
        {"task": s.task, "worker": s.worker, "start_s": r6(s.t0), "end_s": r6(s.t2), "outcome": s.outcome}
        for s in segments
    ]
    return EvalResult(
        scenario=product.name,
        planner=planner_id or getattr(planner, "id", type(planner).__name__),
        seed=seed,
        makespan_s=round(makespan, 6),
        safety_index=round(s_index, 6),
        assignments=assignments,
        rounds=rounds,
        violations=violations,
        min_separation_m=round(min_sep, 6),
        segments=segments,
        finished=finished,
        end_reason=end_reason,
        blocked=sorted(rules.blocked_closure(product, cap.tasks, done)),
    )


def _track(segments: list[Segment], worker: str, start: Vec3, grid: np.ndarray) -> list[np.ndarray]:
    """Sample a worker's piecewise-linear path (move, then hold) on ``grid``: x, y and z."""
    ts = [0.0]
    ps = [start]
    for s in segments:
        if s.worker != worker:
            continue
        ts += [s.t0, s.t1]
        ps += [s.p0, s.p1]
    ts_a = np.asarray(ts)
    ps_a = np.asarray(ps, dtype=float)
    return [np.interp(grid, ts_a, ps_a[:, k]) for k in range(3)]


# 001 Eq. (12) is a pure function of the product and the timeline, and a weight search meets the same timeline
# again and again (PSO-Pareto on cover16: a third of its episodes are new), so it is memoised on both. The entry
# holds the product, so its id is not reused while the entry lives.
SAFETY_MEMO_SIZE = 2048
_SAFETY_MEMO: dict[tuple, tuple[Product, float, float]] = {}


def _safety(product: Product, segments: list[Segment], makespan: float, dt: float) -> tuple[float, float]:
    key = (id(product), makespan, dt, *[(s.task, s.worker, s.t0, s.t1, s.t2, s.p0, s.p1) for s in segments])
    hit = _SAFETY_MEMO.get(key)
    if hit is not None and hit[0] is product:
        return hit[1], hit[2]
    s_index, min_sep = _safety_of(product, segments, makespan, dt)
    if len(_SAFETY_MEMO) >= SAFETY_MEMO_SIZE:
        _SAFETY_MEMO.clear()
    _SAFETY_MEMO[key] = (product, s_index, min_sep)
    return s_index, min_sep


def _safety_of(product: Product, segments: list[Segment], makespan: float, dt: float) -> tuple[float, float]:
    if makespan <= 0:
        return 0.0, math.inf
    cell = product.cell
    grid = np.arange(0.0, makespan, dt)
    hx, hy, hz = _track(segments, "human", cell.human_start, grid)
    rx, ry, rz = _track(segments, "robot", cell.robot_start, grid)
    dx, dy, dz = hx - rx, hy - ry, hz - rz
    # np.linalg.norm(h - r, axis=1) term by term: the squares summed in the same order, so the same bits.
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    sr = np.full(grid.shape, rules.safety_range(cell, None))
    human = [s for s in segments if s.worker == "human"]
    if human:
        # 001 Eq. (1): the range in force while the human works on the task, grid >= t1 and grid < t2 (the
        # grid rises, so each stretch is one slice).
        lo = grid.searchsorted([s.t1 for s in human], "left").tolist()
        hi = grid.searchsorted([s.t2 for s in human], "left").tolist()
        for s, a, b in zip(human, lo, hi, strict=True):
            sr[a:b] = rules.safety_range(cell, product.task(s.task))
    s_index = float(np.sum(sr / np.maximum(d, 1e-3)) * dt / makespan)
    return s_index, float(d.min())


def run_planner(product: Product, planner_id: str, seed: int = 0, config: Mapping[str, Any] | None = None,
                **kwargs: Any) -> EvalResult:
    """Make, reset and evaluate a registered planner."""
    from planner.registry import make

    cfg = {"seed": seed, **(config or {})}
    planner = make(planner_id, product, cfg)
    return evaluate(product, planner, planner_id=planner_id, seed=seed, **kwargs)
