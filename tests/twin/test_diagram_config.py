"""One resolved configuration, the registries, and the twin as a checked diagram of replaceable components."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.core.body import BODY_POINTS
from twin.core.components.human import HumanOutputs
from twin.core.config import ConfigError, resolve
from twin.core.diagram import SPECS, TWIN_WIRING, ComponentSpec, DiagramBuilder, WiringError
from twin.core.orchestrator import Twin, TwinError
from twin.errors import UsageError


# -- resolve() ------------------------------------------------------------------------------
def test_resolve_takes_the_scenario_run_table_and_lets_options_override() -> None:
    sc, cfg = resolve("hdd")
    assert (cfg.planner, cfg.predictor, cfg.seed, cfg.macro_step) == \
        (sc.run.planner, sc.run.predictor, sc.run.seed, sc.run.macro_step)
    _, cfg = resolve("hdd", planner="rhc-v1", seed=7, horizon=2, predictor="rule-v1")
    assert (cfg.planner, cfg.seed, cfg.planner_config["horizon"], cfg.predictor) == ("rhc-v1", 7, 2, "rule-v1")


@pytest.mark.parametrize("opts, option", [({"horizon": 0}, "--horizon"), ({"bus": "can9"}, "--bus"),
                                          ({"mode": "both"}, "--mode"), ({"planner": "nope-v9"}, "--planner"),
                                          ({"predictor": "oracle"}, "--predictor"),
                                          ({"plan": "/no/such/plan.toml"}, "plan"),
                                          ({"max_sim_time": -1.0}, "--max-sim-time")])
def test_resolve_refuses_bad_options_in_one_line(opts, option) -> None:
    with pytest.raises(UsageError) as exc:  # ConfigError and twin.core.options' checks are both UsageErrors
        resolve("toybox", **opts)
    assert option in str(exc.value) and "\n" not in str(exc.value)


def test_config_error_is_a_usage_error() -> None:
    assert issubclass(ConfigError, UsageError)


def test_bus_channels_come_from_one_table() -> None:
    from drivers.screwdriver.bus import DEFAULT_CHANNELS

    _, can = resolve("toybox", bus="socketcan")
    _, udp = resolve("toybox", bus="udp_multicast")
    assert can.channel() == DEFAULT_CHANNELS["socketcan"] and udp.channel() == DEFAULT_CHANNELS["udp_multicast"]
    _, v = resolve("toybox")
    assert v.channel() != v.channel()  # a private virtual channel per twin: two twins never hear each other
    _, named = resolve("toybox", channel="mine")
    assert named.channel() == "mine"


def test_lockstep_from_the_environment(monkeypatch) -> None:
    monkeypatch.setenv("HRC_TWIN_LOCKSTEP", "1")
    assert resolve("toybox")[1].lockstep and not resolve("toybox", lockstep=False)[1].lockstep
    monkeypatch.delenv("HRC_TWIN_LOCKSTEP")
    assert not resolve("toybox")[1].lockstep


# -- registries -----------------------------------------------------------------------------
def test_predictor_and_sink_registries() -> None:
    from importlib.metadata import entry_points

    from planner.predictor import PredictorError, known_predictors, make_predictor
    from twin.core.recorder import SinkError, available_sinks, make_sink

    assert {"none", "rule-v1", "cnn-v1"} <= set(known_predictors())
    assert {ep.name for ep in entry_points(group="hrc_twin.predictors")} >= {"none", "rule-v1", "cnn-v1"}
    assert {ep.name for ep in entry_points(group="hrc_twin.sinks")} >= {"mcap", "rerun"}
    assert {"mcap", "rerun"} <= set(available_sinks())
    assert type(make_predictor("rule-v1")).__name__ == "RulePredictor"
    with pytest.raises(PredictorError, match="known: none"):
        make_predictor("oracle-v0")
    with pytest.raises(SinkError, match="known: mcap"):
        make_sink("parquet", None, None)  # type: ignore[arg-type]


def test_one_predictor_instance_for_twin_and_planner() -> None:
    sc, cfg = resolve("toybox", planner="rhc-v1", predictor="rule-v1", logging=False)
    twin = Twin(sc, cfg)
    try:
        assert twin.predictor is not None and twin.planner.predictor is twin.predictor
    finally:
        twin.close()


# -- the diagram ----------------------------------------------------------------------------
def test_builder_checks_the_wiring() -> None:
    a = ComponentSpec("a", (), ("x",), "once")
    b = ComponentSpec("b", ("x", "y"), (), "once")
    with pytest.raises(WiringError) as exc:
        DiagramBuilder().add(a, object()).add(b, object()).connect("a.x", "b.x").connect("a.z", "b.x").build()
    msg = str(exc.value)
    assert "a has no output port 'z'" in msg and "b.x is fed by 2" in msg and "b.y is fed by 0" in msg
    # The twin's own wiring feeds every input exactly once.
    fed = [dst for _, dst in TWIN_WIRING]
    assert sorted(fed) == sorted(f"{s.name}.{p}" for s in SPECS.values() for p in s.inputs)


class ScriptedHuman:
    """A scripted operator (not the FMU): straight moves at constant speed, the nominal work time, no noise.
    It offers the ports the diagram asks of a human."""

    def __init__(self, start, speed=0.1, sr=0.15):
        self.p = list(start)
        self.speed, self.sr = speed, sr
        self.t = 0.0
        self.input_version = 0
        self.inp = {"command": 0}
        self.goal = None  # (target, arrive_t)
        self.work_end = None
        self.done = 0
        self.state = 0
        self.last_cmd = 0
        self.last_target = None
        self.v = 0.0

    def set_inputs(self, **kw):
        self.input_version += 1
        self.inp.update(kw)

    def do_step(self, t, h):
        assert abs(t - self.t) < 1e-9
        cmd = self.inp.get("command", 0)
        target = tuple(self.inp.get(k, 0.0) for k in ("target_x", "target_y", "target_z"))
        if cmd in (1, 3) and (self.last_cmd != cmd or target != self.last_target):  # a new order, as the FMU
            self.goal = (target, t + math.dist(self.p, target) / self.speed, cmd)
            self.state = 1
            self.last_target = target
        self.last_cmd = cmd
        t_end = t + h
        self.v = 0.0
        if self.goal is not None:
            target, arrive, kind = self.goal
            if t_end >= arrive:
                self.p = list(target)
                self.goal = None
                if kind == 1:
                    self.work_end, self.state = arrive + self.inp["work_time"], 2
                else:
                    self.state = 0
            else:
                f = h / max(arrive - t, h)
                self.p = [a + (b - a) * f for a, b in zip(self.p, target, strict=True)]
                self.v = self.speed
        if self.work_end is not None and t_end >= self.work_end:
            self.done, self.work_end, self.state = self.done + 1, None, 0
        self.t = t_end

    def outputs(self):
        nxt = self.goal[1] if self.goal else self.work_end if self.work_end is not None else 1e30
        return HumanOutputs(*self.p, self.v, self.sr, *self.p, nxt, self.state, self.done, 0, 0, 0, 0, 0)

    def outputs_dict(self, out=None):
        return (out or self.outputs())._asdict()

    def body(self):
        """A standing operator behind the table edge whose right arm ends at the hand (not the FMU's IK)."""
        hand = np.array(self.p)
        b = np.zeros((12, 6))
        x, y = 1.15, hand[1]
        fixed = {"pelvis": (x, y, 0.18), "chest": (x, y, 0.51), "neck": (x, y, 0.68), "head": (x, y, 0.89),
                 "left_shoulder": (x, y - 0.227, 0.68), "right_shoulder": (x, y + 0.227, 0.68),
                 "left_elbow": (x, y - 0.25, 0.36), "left_wrist": (x, y - 0.25, 0.11), "left_hand": (x, y - 0.25, -0.08)}
        for name, p in fixed.items():
            b[BODY_POINTS.index(name), :3] = p
        shoulder = b[BODY_POINTS.index("right_shoulder"), :3]
        b[BODY_POINTS.index("right_elbow"), :3] = (shoulder + hand) / 2 - (0, 0, 0.05)
        b[BODY_POINTS.index("right_wrist"), :3] = hand + (shoulder - hand) * 0.2
        b[BODY_POINTS.index("right_hand"), :3] = hand
        return b

    def terminate(self):
        pass


def test_an_injected_human_runs_the_cell() -> None:
    sc, cfg = resolve("toybox", logging=False)
    human = ScriptedHuman(sc.product.cell.human_start)
    s = Twin(sc, cfg, components={"human": human}).run()
    assert s["finished"] and s["tasks_done"] == len(sc.product.tasks)
    assert any(a["worker"] == "human" for a in s["assignments"]) and human.done > 0


def test_a_human_without_a_port_is_refused() -> None:
    class NoEvents(ScriptedHuman):
        def outputs(self):
            out = super().outputs()._asdict()
            out.pop("next_event_s")
            return type("Out", (), out)()

    sc, cfg = resolve("toybox", logging=False)
    with pytest.raises(TwinError, match="next_event_s"):
        Twin(sc, cfg, components={"human": NoEvents(sc.product.cell.human_start)})


def test_an_injected_sink_hears_the_run_without_files() -> None:
    class Collect:
        def __init__(self):
            self.frames, self.events, self.closed = [], [], False

        def start(self, meta): pass
        def event(self, t, record): self.events.append(record.kind)
        def can(self, frame): pass
        def frame(self, frame): self.frames.append(frame.t)
        def human(self, t, outputs): pass
        def kpi(self, t, values): pass
        def close(self): self.closed = True

    sink = Collect()
    sc, cfg = resolve("toybox", logging=False)
    Twin(sc, cfg, sinks=[sink]).run()
    assert sink.closed and sink.frames and "task_finished" in sink.events


# -- the wiring against the objects ----------------------------------------------------------
@pytest.fixture(scope="module")
def wired():
    """The systems a twin wires (Twin._wire), from one toybox twin."""
    sc, cfg = resolve("toybox", logging=False)
    twin = Twin(sc, cfg)
    try:
        yield dict(twin.diagram.systems)
    finally:
        twin.close()


@pytest.mark.parametrize("wire", TWIN_WIRING, ids=lambda w: f"{w[0]}->{w[1]}")
def test_a_missing_wire_is_refused_naming_the_unfed_input(wire, wired, monkeypatch) -> None:
    from twin.core import diagram

    monkeypatch.setattr(diagram, "TWIN_WIRING", tuple(w for w in TWIN_WIRING if w != wire))
    with pytest.raises(WiringError) as exc:
        diagram.build_twin_diagram(wired)
    assert str(exc.value) == f"input {wire[1]} is fed by 0 outputs (needs exactly 1)"


def test_a_twin_with_a_wire_missing_does_not_start(monkeypatch) -> None:
    from twin.core import diagram

    monkeypatch.setattr(diagram, "TWIN_WIRING", tuple(w for w in TWIN_WIRING if w[1] != "robot.speed_override"))
    sc, cfg = resolve("toybox", logging=False)
    with pytest.raises(TwinError, match=r"wiring: input robot\.speed_override is fed by 0 outputs"):
        Twin(sc, cfg)


def test_every_declared_port_is_carried_by_its_object(wired) -> None:
    """Each port of SPECS names the method or attribute that carries it, and the twin's objects have them."""
    from twin.core.diagram import _resolves, build_twin_diagram

    for spec in SPECS.values():
        assert set(spec.via) == {*spec.inputs, *spec.outputs}, spec.name
        for port, path in spec.via.items():
            assert _resolves(wired[spec.name], path), f"{spec.name}.{port} via {path}"
    build_twin_diagram(wired)  # and the builder agrees


def test_a_port_its_object_lacks_is_refused(wired) -> None:
    from types import SimpleNamespace

    from twin.core.diagram import build_twin_diagram

    link = wired["screwdriver"]
    no_frames = SimpleNamespace(**{m: getattr(link, m) for m in ("due", "exchange", "exchange_between", "next_step",
                                                                 "action")})
    with pytest.raises(WiringError) as exc:
        build_twin_diagram({**wired, "screwdriver": no_frames})
    msg = str(exc.value)
    assert msg == "screwdriver: output port 'frames' is carried by frames, which SimpleNamespace lacks"
    a = ComponentSpec("a", ("x",), ("y",), "once", via={"x": "take", "y": "cell.give", "z": "z"})
    with pytest.raises(WiringError) as exc:
        DiagramBuilder().add(a, SimpleNamespace(take=print, cell=None)).connect("a.y", "a.x").build()
    msg = str(exc.value)
    assert "a: output port 'y' is carried by cell.give" in msg and "a: via names no port 'z'" in msg
    assert "'x'" not in msg


def test_injected_components_are_the_ones_the_run_uses() -> None:
    """An injected human, planner and predictor are wired and asked, not copies or the defaults."""
    from planner.predictor import make_predictor
    from planner.registry import make

    sc, cfg = resolve("toybox", planner="greedy-v1", predictor="rule-v1", logging=False)
    human = ScriptedHuman(sc.product.cell.human_start)
    planner = make("greedy-v1")
    predictor = make_predictor("rule-v1", sc.product, {"seed": cfg.seed})
    calls = {"decide": 0, "predict": 0}
    decide, predict = planner.decide, predictor.predict

    def counted_decide(state):
        calls["decide"] += 1
        return decide(state)

    def counted_predict(*args):
        calls["predict"] += 1
        return predict(*args)

    planner.decide, predictor.predict = counted_decide, counted_predict
    twin = Twin(sc, cfg, components={"human": human, "planner": planner, "predictor": predictor})
    assert twin.diagram.systems["human"].fmu is human and twin.diagram.systems["round"].planner is planner
    assert twin.diagram.systems["round"].predictor is predictor and twin.planner is planner
    s = twin.run()
    assert s["finished"] and calls["decide"] == len(s["rounds"])
    humans = sum(1 for a in s["assignments"] if a["worker"] == "human")
    assert humans > 0 and calls["predict"] == humans and human.done == humans
    assert twin.human.hand == tuple(human.p)  # the hand the twin last saw is the scripted one


# -- the diagram carries the values ------------------------------------------------------------
class RaisedTool:
    """A component between the robot's tool position and the human's input: the tool 0.5 m higher."""

    SPEC = ComponentSpec("raise", ("tcp",), ("tool",), "whenever its output is read",
                         via={"tcp": "tool", "tool": "tool()"})

    def __init__(self) -> None:
        self.u = None
        self.given: list[float] = []

    def bind(self, u, send) -> None:
        self.u = u

    def tool(self):
        p = np.asarray(self.u.tcp(), dtype=float) + (0.0, 0.0, 0.5)
        self.given.append(float(p[2]))
        return p


def test_a_rewired_input_is_what_its_reader_gets(monkeypatch) -> None:
    """The human reads its tool position along its wire: put a component on that wire and the FMU gets the
    component's value (a human that read the robot directly would get the tool 0.5 m lower)."""
    from twin.core import diagram

    raised = RaisedTool()
    wiring = (*(w for w in TWIN_WIRING if w != ("robot.tcp", "human.tool_position")),
              ("robot.tcp", "raise.tcp"), ("raise.tool", "human.tool_position"))
    monkeypatch.setattr(diagram, "TWIN_WIRING", wiring)
    build = diagram.build_twin_diagram
    monkeypatch.setattr(diagram, "build_twin_diagram",
                        lambda systems: build({**systems, "raise": raised}, extra_specs=[RaisedTool.SPEC]))
    sc, cfg = resolve("toybox", logging=False, max_sim_time=20.0)
    twin = Twin(sc, cfg)
    assert twin.diagram.feeds("human.tool_position") == "raise.tool"
    fmu = twin.human.fmu
    got: list[float] = []
    set_inputs = fmu.set_inputs

    def recording(**kw):
        if "robot_z" in kw:
            got.append(float(kw["robot_z"]))
        return set_inputs(**kw)

    fmu.set_inputs = recording
    twin.run()
    # Every tool height the FMU was given is one the component gave (a catch-up and the step share one reading).
    assert got and raised.given and set(got) <= set(raised.given)
    assert min(got) > float(twin.robot.tcp()[2]) + 0.2  # none of them is the robot's own tool height


def test_an_event_output_cannot_feed_a_sampled_input(wired) -> None:
    wiring = (*(w for w in TWIN_WIRING if w[1] != "human.tool_position"), ("ledger.order", "human.tool_position"))
    b = DiagramBuilder()
    for spec in SPECS.values():
        b.add(spec, wired[spec.name])
    with pytest.raises(WiringError) as exc:
        b.connect_all(wiring).build()
    assert str(exc.value) == "wire ledger.order -> human.tool_position joins an event to a sampled value port"
