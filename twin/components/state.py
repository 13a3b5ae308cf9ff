"""``RunState``: what the master knows of the run besides its components' own state."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from planner import rules
from planner.domain import Failure, Product, Task
from planner.rules import Violation


@dataclass
class Active:
    task: Task
    worker: str
    start_s: float
    round: int


@dataclass
class RunState:
    product: Product
    cap: rules.FailureCap
    remaining: list[str] = field(default_factory=list)
    done: set[str] = field(default_factory=set)
    failures: list[Failure] = field(default_factory=list)
    fail_count: dict[str, int] = field(default_factory=dict)
    active: dict[str, Active | None] = field(default_factory=lambda: {"human": None, "robot": None})
    task_state: dict[str, str] = field(default_factory=dict)
    round: int = 0
    last_human_task: str | None = None
    pending_standby: dict[str, Any] | None = None
    makespan: float = 0.0
    tasks_done_seen: int = 0
    need_round: bool = True
    task_event: bool = False  # a task started or ended in this step
    stop_reason: str | None = None
    # Pairings out of the rounds: after a stall (liveness), and vetoed by the supervisor (until a task
    # starts or ends, or the hold passed), with the vetoes counted for a deadlock's blame.
    stall_excluded: set[tuple[str, str]] = field(default_factory=set)
    vetoed: dict[tuple[str, str], float] = field(default_factory=dict)
    vetoes_since_event: dict[tuple[str, str], int] = field(default_factory=dict)
    last_refused: list[Violation] = field(default_factory=list)

    @classmethod
    def start(cls, product: Product, failure_cap: int) -> RunState:
        return cls(product=product, cap=rules.FailureCap(product, failure_cap), remaining=list(product.ids),
                   task_state={tid: "pending" for tid in product.ids})

    def task_of(self, worker: str) -> Task | None:
        a = self.active[worker]
        return a.task if a is not None else None

    def free_workers(self) -> list[str]:
        free = [w for w in ("human", "robot") if self.active[w] is None]
        if self.product.cell.mode == "sequential" and len(free) < 2:
            return []
        return free

    def idle(self) -> dict[str, bool]:
        return {w: self.active[w] is None and bool(self.remaining) for w in ("human", "robot")}
