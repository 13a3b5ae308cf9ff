"""Domain types shared by every planner, the kinematic evaluator and the twin.

Everything here is a frozen value object: a planner can keep references to a
``Product`` or a ``CellState`` without fear that the orchestrator mutates
them behind its back. Units are SI (metres, seconds); positions are in the
world frame with the robot base at the origin and z up.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

Vec3 = tuple[float, float, float]
Worker = Literal["human", "robot"]
WORKERS: tuple[Worker, Worker] = ("human", "robot")

# 003 Table 1: removal relationship between two contacting parts in one direction.
CONTACT_KINDS = ("free", "thread", "perpendicular", "parallel", "remote", "impossible")


@dataclass(frozen=True, slots=True)
class Task:
    """One disassembly task: remove a screw or a part.

    ``human_time`` / ``robot_time`` are 000's S^h / S^r (Eq. 8-9) and 001
    Table 6's working times. ``hazardous`` is 000 Eq. (6): the human may never
    do it. Paper-specific attributes default to neutral values so a planner
    that does not use them can ignore them.
    """

    id: str
    name: str
    kind: Literal["screw", "part"]
    position: Vec3
    condition: Literal["normal", "rusted"] = "normal"
    hazardous: bool = False
    human_time: float = 6.0
    robot_time: float = 2.0
    after: tuple[str, ...] = ()
    module: str = ""
    # 002: AND/OR alternatives, recycling value, complexity and ergonomics ratings.
    exclusive_with: tuple[str, ...] = ()
    # 002 Eq. (9): OR precedence of the AND/OR graph -- at least one of these must be done first.
    after_any: tuple[str, ...] = ()
    value: float = 0.0
    complexity: Mapping[str, str] = field(default_factory=dict)
    strain: Mapping[str, str] = field(default_factory=dict)
    # 003: removal directions and directional contact relations {other: {dir: kind}}.
    directions: tuple[str, ...] = ()
    contacts: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    chance_of_failure: tuple[float, float] | None = None
    # A task the cobot cannot do for a reason other than rust (e.g. out of its range).
    robot_able: bool = True

    @property
    def rusted(self) -> bool:
        return self.condition == "rusted"


@dataclass(frozen=True, slots=True)
class CellSpec:
    """The cell as the planners see it (001 Table 6 defaults)."""

    robot_base: Vec3 = (0.0, 0.0, 0.0)
    robot_start: Vec3 = (0.30, -0.25, 0.30)
    human_start: Vec3 = (0.75, 0.0, 0.10)
    table_center: Vec3 = (0.50, 0.0, 0.0)
    table_size: tuple[float, float] = (1.0, 1.2)
    product_pose: tuple[float, float, float, float] = (0.45, 0.0, 0.0, 0.0)
    hand_speed: float = 0.10
    ee_speed: float = 0.05
    sr1: float = 0.15
    sr2: float = 0.25
    tau: float = 0.02
    comfort_distance: float = 0.30
    # UR5 reach measured from the shoulder (base + 0.089159 m in z).
    robot_reach: float = 0.85
    shoulder_height: float = 0.089159
    # 001 Fig. 1: the cobot's working range is an annulus around its base.
    working_range: tuple[float, float] = (0.0, 0.85)
    mode: Literal["parallel", "sequential"] = "parallel"
    cobot_may_remove_rusted: bool = False
    # 000 Sec. V, Case II: finish one module before starting the next (planner/modules.py).
    finish_modules: bool = False


@dataclass(frozen=True)
class Product:
    """A product to disassemble and the cell it sits in."""

    name: str
    tasks: tuple[Task, ...]
    cell: CellSpec = CellSpec()
    description: str = ""
    directions: tuple[str, ...] = ()
    _index: Mapping[str, int] = field(init=False, repr=False, compare=False)
    # An AND/OR product (002): some tasks are alternatives of others.
    has_alternatives: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_index", {t.id: i for i, t in enumerate(self.tasks)})
        object.__setattr__(self, "has_alternatives", any(t.exclusive_with for t in self.tasks))

    def task(self, task_id: str) -> Task:
        return self.tasks[self._index[task_id]]

    def index(self, task_id: str) -> int:
        return self._index[task_id]

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(t.id for t in self.tasks)


# The rules of the cell (abilities, precedence, alternatives, safety range, admission) live in
# planner/rules.py; these names are looked up there for code written before it existed.
_RULES = ("human_may_do", "robot_may_do", "may_do", "available", "exclusive", "unreachable", "precedence_met")


def __getattr__(name: str):
    if name in _RULES:
        from planner import rules

        return getattr(rules, name)
    raise AttributeError(f"module 'planner.domain' has no attribute {name!r}")


@dataclass(frozen=True, slots=True)
class WorkerState:
    busy: bool
    position: Vec3
    task: str | None = None
    free_at: float = 0.0


@dataclass(frozen=True, slots=True)
class Failure:
    task: str
    worker: Worker
    reason: str
    t: float


@dataclass(frozen=True, slots=True)
class CellState:
    """What a planner sees at the start of a round."""

    t: float
    done: frozenset[str]
    remaining: tuple[str, ...]
    workers: Mapping[str, WorkerState]
    failures: tuple[Failure, ...] = ()
    round: int = 0
    # Task the human just finished (for predictors), if any.
    last_human_task: str | None = None
    # Tasks currently being worked on (not in remaining, not done).
    in_progress: tuple[str, ...] = ()
    # Predicted human stand-by position, filled by the round's predictor.
    predicted_human: Vec3 | None = None
    # (task, worker) pairings that failed too often: admission refuses them (planner.rules).
    blocked: frozenset[tuple[str, str]] = frozenset()

    def free_workers(self) -> list[Worker]:
        return [w for w in WORKERS if w in self.workers and not self.workers[w].busy]


@dataclass(frozen=True, slots=True)
class Assignment:
    task: str
    worker: Worker
    # Removal direction (003), where the planner chooses one.
    direction: str | None = None


@dataclass(frozen=True, slots=True)
class Decision:
    """A planner's answer for one round.

    ``assignments`` are dispatched now (at most one per free worker);
    ``preview`` is the rest of the planned horizon, for review only.
    """

    assignments: tuple[Assignment, ...]
    preview: tuple[Assignment, ...] = ()
    predicted_human: Vec3 | None = None
    cost: float | None = None
    scores: Mapping[str, float] = field(default_factory=dict)
    note: str = ""


# Events a planner may observe (outcomes reported by the evaluator or the twin).
@dataclass(frozen=True, slots=True)
class TaskDone:
    task: str
    worker: Worker
    t: float


@dataclass(frozen=True, slots=True)
class TaskFailed:
    task: str
    worker: Worker
    t: float
    reason: str


@dataclass(frozen=True, slots=True)
class TaskBlocked:
    """A (task, worker) pairing failed ``attempts`` times and will not be admitted again. ``worker`` is None
    when no worker may do the task any more: it is given up, and with it every task that depends on it."""

    task: str
    worker: Worker | None
    t: float
    attempts: int
    reason: str


Event = TaskDone | TaskFailed | TaskBlocked
