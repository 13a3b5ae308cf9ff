"""The twin as a wired diagram of components (in the spirit of Drake's systems framework): the diagram is the
wiring.

Each component declares its input and output ports, how often it needs a step (its rate) and, per port,
where the object carries it (``via``: a dotted path from the object). An output's ``via`` is how its value is
computed: an attribute (``hand``, ``status``), or a method, written with its parentheses (``tcp()``;
``cell_state(t)``: a value the reader asks for at a time). An input's ``via`` names the method that reads it
(sampled ports) or the handler it calls (event ports, :attr:`ComponentSpec.events`: an order, a task, a
step-aside, a re-plan).

The :class:`DiagramBuilder` takes the components -- the defaults the twin builds, or ones a test or a user
injects (a scripted human, a replayed hand track, another sink) -- wires them once and checks the wiring:
every input fed by exactly one output of its kind (sampled or event), every port named on a wire declared by
its component, every port's ``via`` present on the object, and the component's own check (an injected human
must answer ``outputs()`` with every field the others read).

The built :class:`Diagram` then carries the values. It hands each component (``bind``) its inputs, each a
getter that evaluates the output wired to it (``self.u.tool_position()`` is the robot's ``tcp()``, or whatever
feeds that input), and its event outputs, each a sender that calls the handler of every input wired to it
(``self.send.order(task, hint)`` is the human's ``order``). No component holds a reference to another; the
master (:class:`twin.core.master.Master`) calls each component's own step in a fixed order per macro step and
reads what it books (metrics, events) through the diagram's output getters (:meth:`Diagram.output`).
Rewiring an input -- to a component that filters the tool position, say -- changes what its reader gets,
and nothing else (tests/twin/test_diagram_config.py). Each stepped component answers ``next_step(n)``,
the first macro step it needs.

``TWIN_WIRING`` is the twin's diagram; docs/ARCHITECTURE.md draws it (tests/twin/test_architecture_doc.py
holds the two together).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

from twin.core.body import BODY_POINTS


class WiringError(ValueError):
    """The components do not fit together (one line per problem, joined by '; ')."""


@dataclass(frozen=True)
class ComponentSpec:
    """What a component promises: its ports, its rate, a check that an object keeps the promise, per port
    the attribute or method that carries it (``via``: a dotted path from the object, e.g. ``cell.link_poses()``)
    and which of its ports carry events (``events``) rather than sampled values."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    rate: str
    check: Callable[[Any], list[str]] | None = None
    via: Mapping[str, str] = field(default_factory=dict, hash=False)
    events: frozenset[str] = frozenset()


@dataclass(frozen=True)
class Wire:
    src: str  # "component.port" (an output)
    dst: str  # "component.port" (an input)


class Ports:
    """A component's view of its wires: one callable per port, by the port's name (``u.hand()``,
    ``send.order(task, hint)``)."""

    def __init__(self, ports: Mapping[str, Callable[..., Any]]) -> None:
        self.__dict__.update(ports)

    def __repr__(self) -> str:
        return f"Ports({', '.join(self.__dict__)})"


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

    def output(self, ref: str) -> Callable[..., Any]:
        """The getter of output ``ref`` ("component.port"): its value now, computed as its ``via`` says."""
        comp, _, port = ref.partition(".")
        return _getter(self.systems[comp], self.specs[comp].via[port])

    def input(self, ref: str) -> Callable[..., Any]:
        """What input ``ref`` reads: the getter of the output wired to it."""
        return self.output(self.feeds(ref))

    def sender(self, ref: str) -> Callable[..., None]:
        """Event output ``ref``: a callable that passes its arguments to the handler of every input wired to it."""
        handlers = []
        for w in self.wires:
            if w.src == ref:
                comp, _, port = w.dst.partition(".")
                handlers.append(attrgetter(self.specs[comp].via[port])(self.systems[comp]))
        if len(handlers) == 1:
            return handlers[0]

        def send(*args: Any, **kwargs: Any) -> None:
            for h in handlers:
                h(*args, **kwargs)
        return send

    def bind(self) -> None:
        """Hand every component that takes them (``bind(u, send)``) its inputs and its event outputs."""
        for name, spec in self.specs.items():
            system = self.systems[name]
            bind = getattr(system, "bind", None)
            if not callable(bind):
                continue
            u = Ports({p: self.input(f"{name}.{p}") for p in spec.inputs if p not in spec.events})
            send = Ports({p: self.sender(f"{name}.{p}") for p in spec.outputs if p in spec.events})
            bind(u, send)


def _getter(obj: Any, via: str) -> Callable[..., Any]:
    """A sampled output's value from ``obj``: the bound method where ``via`` names one (``tcp()``,
    ``cell_state(t)``: called by the reader, with its arguments), else a getter of the attribute path."""
    if via.endswith(")"):
        return attrgetter(via[:via.index("(")])(obj)
    get = attrgetter(via)
    return lambda: get(obj)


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

        def port(ref: str, kind: str) -> bool | None:
            """Whether port ``ref`` carries events (None: it does not exist)."""
            comp, _, name = ref.partition(".")
            spec = self.specs.get(comp)
            if spec is None:
                problems.append(f"wire names unknown component {comp!r} ({ref})")
            elif name not in (spec.outputs if kind == "output" else spec.inputs):
                problems.append(f"{comp} has no {kind} port {name!r}")
            else:
                return name in spec.events
            return None

        fed: dict[str, int] = {}
        for w in self.wires:
            src, dst = port(w.src, "output"), port(w.dst, "input")
            if src is not None and dst is not None and src != dst:
                kinds = ("an event", "a sampled value")
                problems.append(f"wire {w.src} -> {w.dst} joins {kinds[not src]} to {kinds[not dst]} port")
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
        diagram = Diagram(dict(self.specs), dict(self.systems), list(self.wires))
        diagram.bind()
        return diagram


def _resolves(obj: Any, path: str) -> bool:
    """Whether the dotted attribute ``path`` (a method's parentheses dropped) exists on ``obj`` (a last attribute
    that is None at build time counts: it is filled at the first step)."""
    for part in path.split("(")[0].split("."):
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
# run when the master runs a step (safety, recording, the ledger) or when something changed (round). ``via`` is
# a path from the object the twin wires (``Twin._wire``); an input's via is the method that reads it, or, for
# an event port, the handler the sender calls.
_E = frozenset

SPECS: Mapping[str, ComponentSpec] = {s.name: s for s in (
    ComponentSpec("human", ("order", "release", "aside", "tool_position"),
                  ("hand", "body", "body_version", "outputs", "record", "tasks_done", "pose_probe"),
                  "10 ms while the hand moves; one long doStep over a resting phase, up to next_event_s",
                  _check_human, events=_E({"order", "release", "aside"}),
                  via={"order": "order", "release": "release", "aside": "step_aside", "tool_position": "step",
                       "hand": "hand", "body": "body", "body_version": "body_version", "outputs": "out",
                       "record": "outputs_dict(out)", "tasks_done": "tasks_done", "pose_probe": "pose_for"}),
    ComponentSpec("robot", ("task", "removed", "speed_override", "hand", "safety_range"),
                  ("tcp", "tcp_sample", "tcp_speed", "joints", "link_poses", "arm", "phase", "ended", "path_left"),
                  "2 ms substeps while the arm moves, is slowed or settles; quiescent while it holds a pose at rest",
                  _has("tcp", "tcp_speed", "start", "advance", "next_step", "cell", "executor"),
                  events=_E({"task", "removed"}),
                  via={"task": "start", "removed": "cell.remove_task", "speed_override": "advance",
                       "hand": "show_hand", "safety_range": "show_hand", "tcp": "tcp()", "tcp_sample": "tcp_sample",
                       "tcp_speed": "tcp_speed()",
                       "joints": "cell.joint_positions()", "link_poses": "cell.link_poses()", "arm": "cell",
                       "phase": "phase", "ended": "ended", "path_left": "path_left()"}),
    ComponentSpec("screwdriver", (), ("tool", "frames"),
                  "when a frame is due: every 10 ms while a job runs, else the device's idle status "
                  "and heartbeat (100 ms)", _has("due", "exchange", "exchange_between", "next_step", "action"),
                  via={"tool": "action(task, rng)", "frames": "frames"}),
    ComponentSpec("safety", ("body", "body_version", "hand", "arm", "human_task", "robot_busy"),
                  ("speed_override", "status", "separation", "closest_pair", "safety_range", "monitored_range",
                   "clearances"),
                  "whenever the body or the arm can have moved; skipped steps are counted, not evaluated",
                  _has("measure", "check", "range_in_force", "monitor"),
                  via={"body": "measure", "body_version": "measure", "hand": "measure", "arm": "measure",
                       "human_task": "check", "robot_busy": "check", "speed_override": "override",
                       "status": "status", "separation": "separation", "closest_pair": "closest",
                       "safety_range": "range_in_force()", "monitored_range": "sr_now",
                       "clearances": "clearances()"}),
    ComponentSpec("round", ("cell_state", "outcome"), ("decision",),
                  "when a worker is free and something changed (a task started or ended, a veto expired, a "
                  "re-plan)", _has("decide", "observe"), events=_E({"outcome"}),
                  via={"cell_state": "decide", "outcome": "observe", "decision": "decide(t, round, forced)"}),
    ComponentSpec("ledger", ("decision", "hand", "tcp", "tasks_done", "outputs", "ended", "tool",
                             "replan", "deadlock", "progress"),
                  ("cell_state", "order", "release", "task", "removed", "outcome", "tasks", "human_task",
                   "robot_busy"),
                  "at a round (dispatch) and after every executed step (outcomes)",
                  _has("dispatch", "after_step", "cell_state", "replan", "deadlock", "progress"),
                  events=_E({"replan", "deadlock", "progress", "order", "release", "task", "removed", "outcome"}),
                  via={"decision": "dispatch", "hand": "cell_state",
                       "tcp": "cell_state", "tasks_done": "after_step", "outputs": "after_step",
                       "ended": "after_step", "tool": "dispatch", "replan": "replan", "deadlock": "deadlock",
                       "progress": "progress", "cell_state": "cell_state(t)", "order": "dispatch",
                       "release": "after_step", "task": "dispatch", "removed": "end_task",
                       "outcome": "end_task", "tasks": "state", "human_task": "human_task()",
                       "robot_busy": "robot_busy()"}),
    ComponentSpec("recorder", ("hand", "body", "outputs", "record", "tcp", "tcp_speed", "joints", "link_poses",
                               "status", "separation", "closest_pair", "safety_range", "frames", "phase", "tasks"), (),
                  "/tf, /scene, /kpi 20 Hz and /human 10 Hz while what they show changes; events as they "
                  "happen", _check_sinks,
                  via={p: "after_step" for p in ("hand", "body", "outputs", "record", "tcp", "tcp_speed", "joints",
                                                 "link_poses", "status", "separation", "closest_pair",
                                                 "safety_range", "frames", "phase", "tasks")}),
    ComponentSpec("liveness", ("hand", "body", "body_version", "tcp", "tcp_sample", "status", "path_left", "pose_probe",
                               "clearances", "tasks"), ("aside", "replan", "deadlock", "progress"),
                  "after every executed step; its watchdog deadline is a step the master never skips into",
                  _has("next_step", "after_step", "after_skip"),
                  events=_E({"aside", "replan", "deadlock", "progress"}),
                  via={"hand": "after_step", "body": "aside_target", "body_version": "aside_target",
                       "tcp": "aside_target", "tcp_sample": "after_step", "status": "after_step", "path_left": "swept_path",
                       "pose_probe": "aside_target", "clearances": "aside_target", "tasks": "after_step",
                       "aside": "clear_the_way", "replan": "on_stall", "deadlock": "on_stall",
                       "progress": "after_step"}),
)}

TWIN_WIRING: tuple[tuple[str, str], ...] = (
    # the round: the planner decides on the ledger's view of the cell; the ledger dispatches and books
    ("ledger.cell_state", "round.cell_state"),
    ("round.decision", "ledger.decision"),  # with the predictor's forecast, through the supervisor's gate
    ("ledger.outcome", "round.outcome"),  # the planner hears every task done, failed or blocked (observe)
    ("ledger.order", "human.order"),  # FMU command 1, with 000's stand-by hint
    ("ledger.release", "human.release"),  # the order dropped when the work is done (a rising edge next time)
    ("ledger.task", "robot.task"),  # IK, Ruckig, then the tool action
    ("screwdriver.tool", "ledger.tool"),  # a screw's tool action runs on the CAN link
    ("ledger.removed", "robot.removed"),  # the screw or part leaves the fixture in the scene
    ("human.hand", "ledger.hand"),
    ("robot.tcp", "ledger.tcp"),
    ("human.tasks_done", "ledger.tasks_done"),
    ("human.outputs", "ledger.outputs"),  # the stand-by point the operator picked
    ("robot.ended", "ledger.ended"),
    # the co-simulation
    ("robot.tcp", "human.tool_position"),
    ("safety.speed_override", "robot.speed_override"),
    ("human.hand", "robot.hand"),  # the hand marker in the scene
    ("safety.safety_range", "robot.safety_range"),  # ... and its safety-range sphere
    ("human.body", "safety.body"),
    ("human.body_version", "safety.body_version"),
    ("human.hand", "safety.hand"),
    ("robot.arm", "safety.arm"),  # the arm's capsules and their speeds, from MuJoCo's links
    ("ledger.human_task", "safety.human_task"),  # which safety range applies (001 Eq. 1)
    ("ledger.robot_busy", "safety.robot_busy"),
    # liveness
    ("human.hand", "liveness.hand"),
    ("human.body", "liveness.body"),
    ("human.body_version", "liveness.body_version"),
    ("human.pose_probe", "liveness.pose_probe"),
    ("robot.tcp", "liveness.tcp"),
    ("robot.tcp_sample", "liveness.tcp_sample"),  # the watchdog's progress: the tool where the step left it
    ("robot.path_left", "liveness.path_left"),
    ("safety.status", "liveness.status"),
    ("safety.clearances", "liveness.clearances"),
    ("ledger.tasks", "liveness.tasks"),
    ("liveness.aside", "human.aside"),  # step aside out of the robot's way (FMU command 3)
    ("liveness.replan", "ledger.replan"),
    ("liveness.deadlock", "ledger.deadlock"),
    ("liveness.progress", "ledger.progress"),
    # the recorder
    ("human.hand", "recorder.hand"),
    ("human.body", "recorder.body"),
    ("human.outputs", "recorder.outputs"),
    ("human.record", "recorder.record"),
    ("robot.tcp_sample", "recorder.tcp"),
    ("robot.tcp_speed", "recorder.tcp_speed"),  # /kpi tcp_speed (the monitor uses the closest robot point's)
    ("robot.joints", "recorder.joints"),
    ("robot.link_poses", "recorder.link_poses"),
    ("robot.phase", "recorder.phase"),
    ("safety.status", "recorder.status"),
    ("safety.separation", "recorder.separation"),
    ("safety.closest_pair", "recorder.closest_pair"),
    ("safety.monitored_range", "recorder.safety_range"),  # the range the monitor last checked
    ("screwdriver.frames", "recorder.frames"),
    ("ledger.tasks", "recorder.tasks"),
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
