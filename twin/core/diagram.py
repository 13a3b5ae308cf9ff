"""The twin as a wired diagram of components (in the spirit of Drake's systems framework).

Each component declares its input and output ports, how often it needs a step (its rate) and, per port,
where the object carries it (``via``: the method or attribute, a dotted path from the object). The
:class:`DiagramBuilder` takes the components -- the defaults the twin builds, or ones a test or a user
injects (a scripted human, a replayed hand track, another sink) -- wires them once and checks the wiring:
every input fed by exactly one output, every port named on a wire declared by its component, every port's
``via`` present on the object, and the component's own check (an injected human must answer ``outputs()``
with every field the others read). The components themselves live in :mod:`twin.core.components`.

The wires say what feeds what; they are not channels at run time. The master
(:class:`twin.core.master.Master`) steps the components in a fixed order per macro step and hands some values
over as arguments (the tool position to the human's ``step``, the override to the robot's ``advance``, the
status and frames to the recorder and the watchdog); the components built with references to the others
(the robot to the safety component, liveness and recording to the human, robot and safety, the task ledger
to the human, robot, link and round) read the rest themselves. Each stepped component answers
``next_step(n)``, the first macro step it needs.

``TWIN_WIRING`` is the twin's diagram; docs/ARCHITECTURE.md draws it (tests/twin/test_architecture_doc.py
holds the two together).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from twin.core.body import BODY_POINTS


class WiringError(ValueError):
    """The components do not fit together (one line per problem, joined by '; ')."""


@dataclass(frozen=True)
class ComponentSpec:
    """What a component promises: its ports, its rate, a check that an object keeps the promise, and per port
    the method or attribute that carries it (``via``: a dotted path from the object, e.g. ``cell.link_poses``)."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    rate: str
    check: Callable[[Any], list[str]] | None = None
    via: Mapping[str, str] = field(default_factory=dict, hash=False)


@dataclass(frozen=True)
class Wire:
    src: str  # "component.port" (an output)
    dst: str  # "component.port" (an input)


@dataclass
class Diagram:
    specs: dict[str, ComponentSpec]
    systems: dict[str, Any]
    wires: list[Wire]

    def feeds(self, dst: str) -> str:
        """The output port that feeds input ``dst``."""
        return next(w.src for w in self.wires if w.dst == dst)

    def table(self) -> list[tuple[str, str, str, str]]:
        """(component, inputs, outputs, rate) rows, for the docs and ``repr``."""
        return [(s.name, ", ".join(s.inputs), ", ".join(s.outputs), s.rate) for s in self.specs.values()]


@dataclass
class DiagramBuilder:
    specs: dict[str, ComponentSpec] = field(default_factory=dict)
    systems: dict[str, Any] = field(default_factory=dict)
    wires: list[Wire] = field(default_factory=list)

    def add(self, spec: ComponentSpec, system: Any) -> DiagramBuilder:
        if spec.name in self.specs:
            raise WiringError(f"component {spec.name!r} added twice")
        self.specs[spec.name] = spec
        self.systems[spec.name] = system
        return self

    def connect(self, src: str, dst: str) -> DiagramBuilder:
        self.wires.append(Wire(src, dst))
        return self

    def connect_all(self, wires: Iterable[tuple[str, str]]) -> DiagramBuilder:
        for src, dst in wires:
            self.connect(src, dst)
        return self

    def build(self) -> Diagram:
        problems: list[str] = []

        def port(ref: str, kind: str) -> None:
            comp, _, name = ref.partition(".")
            spec = self.specs.get(comp)
            if spec is None:
                problems.append(f"wire names unknown component {comp!r} ({ref})")
            elif name not in (spec.outputs if kind == "output" else spec.inputs):
                problems.append(f"{comp} has no {kind} port {name!r}")

        fed: dict[str, int] = {}
        for w in self.wires:
            port(w.src, "output")
            port(w.dst, "input")
            fed[w.dst] = fed.get(w.dst, 0) + 1
        for spec in self.specs.values():
            for name in spec.inputs:
                n = fed.get(f"{spec.name}.{name}", 0)
                if n != 1:
                    problems.append(f"input {spec.name}.{name} is fed by {n} outputs (needs exactly 1)")
            system = self.systems[spec.name]
            for name, path in spec.via.items():
                if name not in spec.inputs and name not in spec.outputs:
                    problems.append(f"{spec.name}: via names no port {name!r}")
                elif not _resolves(system, path):
                    kind = "input" if name in spec.inputs else "output"
                    problems.append(f"{spec.name}: {kind} port {name!r} is carried by {path}, which "
                                    f"{type(system).__name__} lacks")
            if spec.check is not None:
                problems += [f"{spec.name}: {p}" for p in spec.check(system)]
        if problems:
            raise WiringError("; ".join(problems))
        return Diagram(dict(self.specs), dict(self.systems), list(self.wires))


def _resolves(obj: Any, path: str) -> bool:
    """Whether the dotted attribute ``path`` exists on ``obj`` (an attribute that is None at build time
    counts: it is filled at the first step)."""
    for part in path.split("."):
        if obj is None or not hasattr(obj, part):
            return False
        obj = getattr(obj, part)
    return True


# -- the twin's components ----------------------------------------------------------------

HUMAN_OUTPUTS = ("hand", "hand_x", "hand_y", "hand_z", "hand_speed_now", "safety_range", "standby_x", "standby_y",
                 "standby_z", "next_event_s", "state", "tasks_done")


def _check_human(obj: Any) -> list[str]:
    """The FMU adapter's ports, on the object a user may inject (the component wraps it as ``fmu``)."""
    obj = getattr(obj, "fmu", obj)
    problems = [f"missing {m}()" for m in ("set_inputs", "do_step", "outputs", "outputs_dict", "terminate", "body")
                if not callable(getattr(obj, m, None))]
    if not hasattr(obj, "input_version"):
        problems.append("missing input_version (a counter bumped by set_inputs)")
    if not problems:
        out = obj.outputs()
        problems += [f"outputs() lacks port {p!r}" for p in HUMAN_OUTPUTS if not hasattr(out, p)]
        shape = getattr(obj.body(), "shape", None)
        if shape != (len(BODY_POINTS), 6):
            problems.append(f"body() must give the {len(BODY_POINTS)} body points with their velocities as a "
                            f"({len(BODY_POINTS)}, 6) array (twin.core.body.BODY_POINTS), got shape {shape}")
    return problems


def _has(*methods: str) -> Callable[[Any], list[str]]:
    def check(obj: Any) -> list[str]:
        return [f"missing {m}" for m in methods if not hasattr(obj, m)]
    return check


def _check_sinks(obj: Any) -> list[str]:
    need = ("start", "event", "can", "frame", "human", "kpi", "close")
    return [f"sink {type(s).__name__} lacks {m}()" for s in getattr(obj, "sinks", []) for m in need
            if not callable(getattr(s, m, None))]


# A component with ``next_step(n)`` is asked by the master for the first macro step it needs; the others
# run when the master runs a step (safety, recording) or when something changed (round). ``via`` is a path
# from the object the twin wires (``Twin._wire``): the human's FMU fields are read from ``fmu.outputs()``
# (``_check_human`` checks them one by one); a method's argument or result is the port where the path names
# a method (``step``: the tool position it is given; ``advance``: the outcome it returns).
_FMU_FIELDS = {p: "fmu.outputs" for p in HUMAN_OUTPUTS if p != "hand"}

SPECS: Mapping[str, ComponentSpec] = {s.name: s for s in (
    ComponentSpec("human", ("order", "aside", "tool_position"), (*HUMAN_OUTPUTS, "body"),
                  "10 ms while the hand moves; one long doStep over a resting phase, up to next_event_s",
                  _check_human,
                  via={"order": "order", "aside": "step_aside", "tool_position": "step", "hand": "hand",
                       **_FMU_FIELDS, "body": "body"}),
    ComponentSpec("robot", ("task", "speed_override", "hand"),
                  ("tcp", "tcp_speed", "joints", "link_poses", "phase", "outcome", "quiescent_until"),
                  "2 ms substeps while the arm moves, is slowed or settles; quiescent while it holds a pose at rest",
                  _has("tcp", "tcp_speed", "start", "advance", "next_step", "cell", "executor"),
                  via={"task": "start", "speed_override": "advance", "hand": "cell.set_hand", "tcp": "tcp",
                       "tcp_speed": "tcp_speed", "joints": "cell.joint_positions", "link_poses": "cell.link_poses",
                       "phase": "phase", "outcome": "advance", "quiescent_until": "quiet_until"}),
    ComponentSpec("screwdriver", ("job",), ("job_outcome", "frames"),
                  "when a frame is due: every 10 ms while a job runs, else the device's idle status "
                  "and heartbeat (100 ms)", _has("due", "exchange", "exchange_between", "next_step", "action"),
                  via={"job": "action", "job_outcome": "action", "frames": "exchange"}),
    ComponentSpec("safety", ("body", "hand", "link_poses"),
                  ("speed_override", "stops", "violations", "separation", "closest_pair"),
                  "whenever the body or the arm can have moved; skipped steps are counted, not evaluated",
                  _has("measure", "check", "safety_range", "monitor"),
                  via={"body": "measure", "hand": "measure", "link_poses": "measure", "speed_override": "override",
                       "stops": "check", "violations": "check", "separation": "separation",
                       "closest_pair": "closest"}),
    ComponentSpec("round", ("hand", "tcp", "tasks_done", "outcome", "replan"), ("order", "task", "predicted_human"),
                  "when a worker is free and something changed (a task started or ended, a veto expired, a "
                  "re-plan)", _has("decide", "observe"),
                  via={p: "decide" for p in ("hand", "tcp", "tasks_done", "outcome", "replan", "order", "task",
                                             "predicted_human")}),
    ComponentSpec("recorder", ("hand", "body", "tcp", "tcp_speed", "joints", "link_poses", "speed_override",
                               "closest_pair", "frames", "phase", "predicted_human"), (),
                  "/tf, /scene, /kpi 20 Hz and /human 10 Hz while what they show changes; events as they "
                  "happen", _check_sinks,
                  via={"hand": "human.hand", "body": "human.body", "tcp": "after_step", "tcp_speed": "after_step",
                       "joints": "robot.cell.joint_positions", "link_poses": "robot.cell.link_poses",
                       "speed_override": "after_step", "closest_pair": "safety.closest", "frames": "after_step",
                       "phase": "robot.phase", "predicted_human": "event"}),
    ComponentSpec("liveness", ("hand", "body", "tcp", "stops"), ("aside", "replan", "deadlock"),
                  "after every executed step; its watchdog deadline is a step the master never skips into",
                  _has("next_step", "after_step", "after_skip"),
                  via={"hand": "after_step", "body": "human.body", "tcp": "after_step", "stops": "after_step",
                       "aside": "clear_the_way", "replan": "on_stall", "deadlock": "deadlock"}),
)}

TWIN_WIRING: tuple[tuple[str, str], ...] = (
    ("round.order", "human.order"),
    ("liveness.aside", "human.aside"),  # step aside out of the robot's way (FMU command 3)
    ("robot.tcp", "human.tool_position"),
    ("round.task", "robot.task"),
    ("safety.speed_override", "robot.speed_override"),
    ("human.hand", "robot.hand"),  # the hand marker in the scene
    ("robot.phase", "screwdriver.job"),  # the tool action at the task point starts a job
    ("human.body", "safety.body"),
    ("human.hand", "safety.hand"),
    ("robot.link_poses", "safety.link_poses"),  # the arm's capsules and their speeds, from MuJoCo's links
    ("human.hand", "round.hand"),
    ("robot.tcp", "round.tcp"),
    ("human.tasks_done", "round.tasks_done"),
    ("robot.outcome", "round.outcome"),
    ("liveness.replan", "round.replan"),
    ("human.hand", "recorder.hand"),
    ("human.body", "recorder.body"),
    ("safety.closest_pair", "recorder.closest_pair"),
    ("robot.tcp", "recorder.tcp"),
    ("robot.tcp_speed", "recorder.tcp_speed"),  # /kpi tcp_speed (the monitor uses the closest robot point's)
    ("robot.joints", "recorder.joints"),
    ("robot.link_poses", "recorder.link_poses"),
    ("safety.speed_override", "recorder.speed_override"),
    ("screwdriver.frames", "recorder.frames"),
    ("robot.phase", "recorder.phase"),
    ("round.predicted_human", "recorder.predicted_human"),
    ("human.hand", "liveness.hand"),
    ("human.body", "liveness.body"),
    ("robot.tcp", "liveness.tcp"),
    ("safety.stops", "liveness.stops"),
)


def build_twin_diagram(systems: Mapping[str, Any], extra_wires: Iterable[tuple[str, str]] = (),
                       extra_specs: Iterable[ComponentSpec] = ()) -> Diagram:
    """The twin's diagram over ``systems`` (one object per component name in :data:`SPECS`), checked."""
    b = DiagramBuilder()
    for spec in (*SPECS.values(), *extra_specs):
        if spec.name not in systems:
            raise WiringError(f"component {spec.name!r} missing")
        b.add(spec, systems[spec.name])
    return b.connect_all((*TWIN_WIRING, *extra_wires)).build()
