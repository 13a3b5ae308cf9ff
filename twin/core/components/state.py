"""``RunState``: the task ledger -- what the master knows of the run besides its components' own state -- and
the names of its states: a task's status and how a run ends."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from planner import rules
from planner.domain import WORKERS, Failure, Product, Task, Worker
from planner.rules import Violation


class TaskStatus(StrEnum):
    """A task's state in the ledger (the recorder colours the task by it: /scene, Rerun)."""

    PENDING = "pending"
    ACTIVE = "active"
    DONE = "done"
    FAILED = "failed"  # its last attempt failed; back in the pool
    BLOCKED = "blocked"  # failed too often by every worker that may do it (planner.rules.FailureCap)


class EndReason(StrEnum):
    """How a run ended: the kind of ``summary.json``'s ``end_reason`` (the text adds the detail, e.g.
    ``max_sim_time 60 s reached``, ``error: ValueError: ...``)."""

    FINISHED = "finished"
    BLOCKED = "blocked"  # every task done that the failure cap left
    DEADLOCK = "deadlock"
    TIME_LIMIT = "max_sim_time"
    INTERRUPTED = "interrupted"
    ERROR = "error"
    INCOMPLETE = "incomplete"  # the disk filled up

    @classmethod
    def of(cls, reason: str) -> EndReason:
        """The kind of an ``end_reason`` text."""
        head = str(reason).split(":", 1)[0].split(" ", 1)[0]
        try:
            return cls(head)
        except ValueError:
            raise ValueError(f"unknown end reason {reason!r}") from None

    @property
    def unfinished(self) -> bool:
        """A run that ended without doing its work (exit status 3 at the command line)."""
        return self in (EndReason.BLOCKED, EndReason.DEADLOCK, EndReason.TIME_LIMIT)


@dataclass
class Active:
    task: Task
    worker: Worker
    start_s: float
    round: int


@dataclass
class RunState:
    product: Product
    cap: rules.FailureCap
    remaining: list[str] = field(default_factory=list)
    done: set[str] = field(default_factory=set)
    failures: list[Failure] = field(default_factory=list)
    active: dict[Worker, Active | None] = field(default_factory=lambda: {w: None for w in WORKERS})
    task_state: dict[str, TaskStatus] = field(default_factory=dict)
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
                   task_state={tid: TaskStatus.PENDING for tid in product.ids})

    def task_of(self, worker: Worker) -> Task | None:
        a = self.active[worker]
        return a.task if a is not None else None

    def free_workers(self) -> list[Worker]:
        free = [w for w in WORKERS if self.active[w] is None]
        if self.product.cell.mode == "sequential" and len(free) < 2:
            return []
        return free

    def idle(self) -> dict[Worker, bool]:
        return {w: self.active[w] is None and bool(self.remaining) for w in WORKERS}
