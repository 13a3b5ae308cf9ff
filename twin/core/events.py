"""The one event vocabulary of a run.

The orchestrator emits these records; every sink (MCAP, Rerun, the summary)
consumes the same stream, so the logs can never disagree about what
happened. Records are plain frozen dataclasses with JSON-friendly fields and
a ``kind`` that names them on the wire (``/events`` in MCAP).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar


@dataclass(frozen=True)
class Record:
    kind: ClassVar[str] = "record"
    # Severity for text logs (foxglove.Log levels: 1 debug, 2 info, 3 warning, 4 error).
    level: ClassVar[int] = 2

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["kind"] = self.kind
        return d

    def text(self) -> str:
        fields = ", ".join(f"{k}={v}" for k, v in asdict(self).items() if v not in (None, "", [], {}))
        return f"{self.kind}: {fields}"


@dataclass(frozen=True)
class RunStarted(Record):
    kind: ClassVar[str] = "run_started"
    run_id: str
    scenario: str
    planner: str
    predictor: str
    seed: int
    macro_step_s: float
    mode: str


@dataclass(frozen=True)
class RoundStarted(Record):
    kind: ClassVar[str] = "round_started"
    round: int
    remaining: list[str]
    done: list[str]
    free: list[str]
    human: list[float]
    robot: list[float]
    failures: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class DecisionMade(Record):
    kind: ClassVar[str] = "decision"
    round: int
    planner: str
    decision: list[dict[str, Any]]
    preview: list[dict[str, Any]]
    cost: float | None
    predicted_human: list[float] | None
    predictor: str
    predicted_direction: int | None = None
    scores: dict[str, float] = field(default_factory=dict)
    note: str = ""

    def text(self) -> str:
        d = ", ".join(f"{a['task']}->{a['worker']}" for a in self.decision) or "wait"
        p = ", ".join(f"{a['task']}->{a['worker']}" for a in self.preview)
        return f"round {self.round}: {d}" + (f" (preview {p})" if p else "")


@dataclass(frozen=True)
class TaskStarted(Record):
    kind: ClassVar[str] = "task_started"
    task: str
    worker: str
    round: int


@dataclass(frozen=True)
class TaskFinished(Record):
    kind: ClassVar[str] = "task_finished"
    task: str
    worker: str
    start_s: float
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TaskFailedRecord(Record):
    kind: ClassVar[str] = "task_failed"
    level: ClassVar[int] = 3
    task: str
    worker: str
    start_s: float
    reason: str
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StandbyObserved(Record):
    """The human reached stand-by after a task: actual vs predicted position (000 Sec. III)."""

    kind: ClassVar[str] = "standby"
    task: str
    round: int
    actual: list[float]
    predicted: list[float] | None
    error_m: float | None
    actual_direction: int | None = None
    predicted_direction: int | None = None


@dataclass(frozen=True)
class ProtectiveStop(Record):
    """A protective stop begins (``active``) or ends: the whole-body separation and the stop distance on the
    same scale, and the closest pair (body part, robot link) that set them."""

    kind: ClassVar[str] = "protective_stop"
    level: ClassVar[int] = 3
    active: bool
    separation_m: float
    protective_distance_m: float
    human_part: str | None = None
    robot_link: str | None = None


@dataclass(frozen=True)
class SafetyViolation(Record):
    """A broken rule of the cell: ``rule`` is a ``planner.rules.ViolationKind`` value (``hazardous_to_human``,
    ``precedence``, ``ssm``...), with the task and worker it concerns; ``detail`` is for people only."""

    kind: ClassVar[str] = "violation"
    level: ClassVar[int] = 4
    rule: str
    detail: str
    separation_m: float | None = None
    task: str | None = None
    worker: str | None = None
    human_part: str | None = None
    robot_link: str | None = None


@dataclass(frozen=True)
class TaskBlockedRecord(Record):
    """A (task, worker) pairing failed ``attempts`` times and is not admitted again; ``worker`` None: the task
    is given up (no worker may do it any more), with every task that depends on it."""

    kind: ClassVar[str] = "task_blocked"
    level: ClassVar[int] = 3
    task: str
    worker: str | None
    attempts: int
    reason: str


@dataclass(frozen=True)
class Deadlock(Record):
    """The watchdog found no progress it could resolve: who blocks whom, why, and since when."""

    kind: ClassVar[str] = "deadlock"
    level: ClassVar[int] = 4
    blocker: str
    blocked: str
    reason: str
    since_s: float
    human_part: str | None = None  # the body part and robot link that block, when a protective stop does
    robot_link: str | None = None


@dataclass(frozen=True)
class Message(Record):
    kind: ClassVar[str] = "message"
    text_: str

    def text(self) -> str:
        return self.text_


@dataclass(frozen=True)
class RunFinished(Record):
    kind: ClassVar[str] = "run_finished"
    interrupted: bool
    makespan_s: float
    reason: str = ""


@dataclass(frozen=True)
class SupervisorAction(Record):
    """A supervisor's intervention or parameter change (``/supervisor`` in MCAP).

    Only simulated facts: who (the WebSocket client's id and the name it gave), what, the outcome. The
    wall-clock moment of each action goes to the ``supervisor_wall_clock`` metadata record, so a scripted
    supervisor gives the same payloads on every run with the same seed.
    """

    kind: ClassVar[str] = "supervisor"
    seq: int
    client_id: int
    client: str
    action: str  # approve | veto | reassign | pause | resume | hazard | param | timeout
    accepted: bool
    detail: str = ""
    round: int | None = None
    task: str | None = None
    worker: str | None = None
    value: Any = None

    @property
    def level(self) -> int:  # type: ignore[override]
        return 2 if self.accepted else 3

    def text(self) -> str:
        what = " ".join(str(x) for x in (self.action, self.task, self.worker) if x)
        if self.value is not None:
            what += f" = {self.value}"
        if self.round is not None:
            what += f" (round {self.round})"
        return f"supervisor {self.client or self.client_id}: {what}: " + (
            "accepted" if self.accepted else f"refused: {self.detail}")


@dataclass(frozen=True)
class CanFrame:
    """A CAN frame on the screwdriver bus, stamped with simulated time."""

    t: float
    arbitration_id: int
    data: bytes
    direction: str  # "tx" (driver -> device) or "rx"
    name: str = ""
    signals: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "t_s": self.t,
            "id": self.arbitration_id,
            "name": self.name,
            "direction": self.direction,
            "data_hex": self.data.hex(),
            "signals": self.signals,
        }


@dataclass
class Frame:
    """A snapshot of the cell at one instant (continuous data, sampled)."""

    t: float
    q: list[float]
    link_poses: dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]
    tcp: tuple[float, float, float]
    tcp_speed: float
    hand: tuple[float, float, float]
    hand_speed: float
    safety_range: float
    separation: float  # whole body to whole robot, surface to surface
    protective_distance: float
    speed_override: float
    human_state: int
    robot_phase: str
    task_states: dict[str, str]  # id -> "pending" | "active" | "done" | "failed"
    human_outputs: dict[str, float] = field(default_factory=dict)
    # The operator's body points (12, >= 3; twin.core.body.BODY_POINTS), the closest pair's surface points (human
    # side, robot side) with the pair's names, and the hand-to-tool distance beside the whole-body one.
    body: Any = None
    closest: tuple | None = None
    hand_separation: float | None = None
