"""The run's state in one place: what a snapshot of a twin holds, and how it goes back.

A :class:`Context` holds every stateful part of a run -- the master's clock and ledger, MuJoCo's data, the
FMU, the CAN link, the safety monitor, the watchdog, the recorder's position, the planner and every random
stream -- and, per part, the attributes that are run state. The components of the diagram keep no run state
of their own: each declares its run state (:func:`run_state`), which lives in one record per component
(:class:`RunRecord`) that the Context holds by the component's name; the component's state attributes are
views onto that record. Everything else a component holds (models, buses, compiled tables, views into
MuJoCo's memory, its wires) is structure: built once, shared by a snapshot, never copied.

``snapshot()`` copies the state of all parts in one pass, so objects that two parts share (a job handle the
driver and the tool action both hold, the master's generator that a removal model draws from) stay shared
in the copy. ``restore(snapshot)`` copies it back, into this run or into another run built from the same
scenario and configuration (:meth:`twin.core.orchestrator.Twin.fork`): references to the source run's parts are
mapped to this run's parts by name. A snapshot can be restored any number of times.

Three parts are not Python state and have hooks of their own: MuJoCo's ``MjData`` (``mj_copyData``, with the
few model fields the twin changes while it runs: the removed tasks' colours, the safety-range sphere), the
FMU (``fmi2GetFMUstate`` serialised, so it moves between instances) and the Ruckig trajectories (recomputed
from the inputs that made them). Buses carry the frames in flight between two exchanges.
"""

from __future__ import annotations

import copy
import weakref
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

import numpy as np

from twin.errors import UserError

_DEEP = "__deep_hook__"


class RunRecord:
    """A component's run state, held by the run's Context (``Context.records``); its fields are the names the
    component declared with :func:`run_state`."""

    def __repr__(self) -> str:
        return f"RunRecord({', '.join(vars(self))})"


def run_state(*names: str):
    """Class decorator: the instance attributes ``names`` are the component's run state. They live in one
    :class:`RunRecord` per instance (``_run``, handed to the run's Context), and the attributes are views onto
    it: the component reads and writes them as before, and a snapshot copies the record whole."""

    def setter(name: str):
        def set_(self, value) -> None:
            run = self.__dict__.get("_run")
            if run is None:
                run = self.__dict__["_run"] = RunRecord()
            setattr(run, name, value)
        return set_

    def deco(cls):
        for name in names:
            # The getter is C (attrgetter): reading run state costs about what a plain attribute does.
            setattr(cls, name, property(attrgetter(f"_run.{name}"), setter(name),
                                        doc="run state: held by the run's Context (twin.core.context.run_state)"))
        cls.RUN_STATE = tuple(getattr(cls, "RUN_STATE", ())) + tuple(names)
        return cls
    return deco


def record_of(component: Any) -> RunRecord:
    """The run-state record of a component declared with :func:`run_state`."""
    return component.__dict__["_run"]


class ForkError(UserError):
    """A run that cannot be snapshotted (a part without state hooks: a planner, an injected human); one line."""


@dataclass(frozen=True)
class Part:
    """One stateful object: ``keys`` are its run-state attributes; ``shallow`` those among them that are
    append-only lists of immutable records (copied by reference, element by element); ``refs`` objects kept
    by reference; ``save``/``load`` a
    hook for state that is not Python attributes (its result is copied like the rest)."""

    keys: tuple[str, ...] = ()
    shallow: tuple[str, ...] = ()
    refs: tuple[str, ...] = ()  # kept by reference: objects the run replaces, never changes (a Trajectory)
    save: Callable[[Any], Any] | None = None
    load: Callable[[Any, Any], None] | None = None
    deep: bool = False  # the hook's result is live state (a planner's attributes): copied like the keys


@dataclass
class Snapshot:
    """A run's state at one macro step. ``t_s`` and ``round`` say where; ``parts`` are the live objects it
    was taken from (by name), so a restore elsewhere can map them."""

    n: int
    t_s: float
    round: int
    data: dict[str, dict[str, Any]]
    parts: dict[str, Any] = field(repr=False)
    shared: list[Any] = field(repr=False, default_factory=list)
    refs: dict[str, dict[str, Any]] = field(repr=False, default_factory=dict)  # by reference (and shallow lists)
    hooks: dict[str, Any] = field(repr=False, default_factory=dict)  # what the parts' save hooks returned


class Context:
    """The stateful parts of one run, by name, with the structure they share."""

    def __init__(self) -> None:
        self.parts: dict[str, tuple[Any, Part]] = {}
        self.shared: list[Any] = []
        self.records: dict[str, RunRecord] = {}  # the components' run state, by component name

    def hold(self, name: str, component: Any) -> None:
        """Hold the run state of ``component`` (declared with :func:`run_state`) as part ``name``: the whole
        record is state, the component itself is structure."""
        record = record_of(component)
        missing = [k for k in component.RUN_STATE if not hasattr(record, k)]
        if missing:
            raise ValueError(f"{name}: run state {', '.join(missing)} never set")
        self.records[name] = record
        self.add(name, record, Part(keys=tuple(component.RUN_STATE)))
        self.share([component])

    def add(self, name: str, obj: Any, part: Part) -> None:
        if name in self.parts:
            raise ValueError(f"context part {name!r} added twice")
        self.parts[name] = (obj, part)

    def share(self, objs: Iterable[Any]) -> None:
        """Objects that are structure, never state: a snapshot keeps references to them."""
        self.shared.extend(objs)

    def _memo(self) -> dict[int, Any]:
        memo = {id(o): o for o in self.shared}
        for obj, _ in self.parts.values():
            memo[id(obj)] = obj
        return memo

    def snapshot(self, n: int, t_s: float, round_no: int) -> Snapshot:
        raw: dict[str, dict[str, Any]] = {}
        for name, (obj, part) in self.parts.items():
            raw[name] = {k: getattr(obj, k) for k in part.keys if k not in part.shallow and k not in part.refs}
            if part.deep:
                raw[name][_DEEP] = part.save(obj)
        data = fast_copy(raw, self._memo())
        # Any other hook's result is the snapshot's own already (a fresh copy): it is not copied again.
        hooks = {name: part.save(obj) for name, (obj, part) in self.parts.items()
                 if part.save is not None and not part.deep}
        refs: dict[str, dict[str, Any]] = {}
        for name, (obj, part) in self.parts.items():
            if part.refs or part.shallow:
                refs[name] = {k: getattr(obj, k) for k in part.refs}
                refs[name].update((k, tuple(getattr(obj, k))) for k in part.shallow)
        return Snapshot(n, t_s, round_no, data, {name: obj for name, (obj, _) in self.parts.items()},
                        list(self.shared), refs, hooks)

    def restore(self, snap: Snapshot, skip: tuple[str, ...] = ()) -> None:
        """Put every part back as ``snap`` has it (but the ``skip`` parts, left as they are)."""
        if set(snap.data) != set(self.parts):
            missing = sorted(set(snap.data) ^ set(self.parts))
            raise ForkError(f"snapshot does not fit this run: parts {', '.join(missing)} differ")
        if len(snap.shared) != len(self.shared):
            raise ForkError("snapshot does not fit this run: it was taken from another scenario or configuration")
        # The source run's structure and parts are this run's, by position and by name.
        memo = {id(src): own for src, own in zip(snap.shared, self.shared, strict=True)}
        for name, (obj, _) in self.parts.items():
            memo[id(snap.parts[name])] = obj
        data = fast_copy({n: d for n, d in snap.data.items() if n not in skip}, memo)
        for name, (obj, part) in self.parts.items():
            if name in skip:
                continue
            values = data[name]
            deep = values.pop(_DEEP, None)
            for k, v in values.items():
                setattr(obj, k, v)
            for k, v in snap.refs.get(name, {}).items():
                setattr(obj, k, list(v) if k in part.shallow else v)
            if part.load is not None:
                part.load(obj, deep if part.deep else snap.hooks.get(name))  # a load never changes saved state


_ATOMIC = frozenset({int, float, bool, str, bytes, type(None), complex, range, type})
_MISSING = object()


def fast_copy(v: Any, memo: dict[int, Any]) -> Any:
    """``copy.deepcopy(v, memo)`` for the run's state, faster where it is plain data: numbers and strings as
    they are, lists, dicts, tuples, sets and numpy arrays copied here (through ``memo``, so what two parts
    share stays shared), anything else by ``copy.deepcopy`` with the same memo."""
    t = type(v)
    if t in _ATOMIC:
        return v
    i = id(v)
    y = memo.get(i, _MISSING)
    if y is not _MISSING:
        return y
    if t is dict:
        y = {k: fast_copy(x, memo) for k, x in v.items()}
    elif t is list:
        y = [fast_copy(x, memo) for x in v]
    elif t is tuple:
        y = tuple(fast_copy(x, memo) for x in v)
        if all(a is b for a, b in zip(y, v, strict=True)):
            y = v
    elif t is set or t is frozenset:
        y = t(fast_copy(x, memo) for x in v)
    elif t is np.ndarray:
        y = v.copy()
    else:
        return copy.deepcopy(v, memo)
    memo[i] = y
    return y


def fields_of(obj: Any, *, exclude: Iterable[str] = ()) -> tuple[str, ...]:
    """Every instance attribute of ``obj`` but ``exclude`` (for parts whose attributes are all state)."""
    skip = set(exclude)
    return tuple(k for k in vars(obj) if k not in skip)


# -- the twin's parts ---------------------------------------------------------------------------------------

class _DataCopy:
    """A copy of ``MjData`` whose buffer goes back to its cell's pool when the snapshot is dropped: allocating
    an ``MjData`` (its arena) costs some 0.4 ms, copying one into a spare some 6 us."""

    __slots__ = ("data", "__weakref__")

    def __init__(self, cell) -> None:
        import mujoco

        pool = cell.__dict__.setdefault("_snapshot_pool", [])
        self.data = pool.pop() if pool else mujoco.MjData(cell.model)
        mujoco.mj_copyData(self.data, cell.model, cell.data)
        weakref.finalize(self, pool.append, self.data)


def _save_mujoco(cell) -> tuple:
    m = cell.model
    # All of MjData, derived quantities included: after mj_step they belong to the step's start, which no
    # mj_forward from the restored state would give back. Then the model fields the twin changes while it
    # runs: removed tasks' colours, the capsules' sizes and bounds (segment lengths, the safety-range sphere).
    return _DataCopy(cell), m.geom_rgba.copy(), m.geom_size.copy(), m.geom_rbound.copy()


def _load_mujoco(cell, saved) -> None:
    import mujoco

    data, rgba, size, rbound = saved
    mujoco.mj_copyData(cell.data, cell.model, data.data)
    m = cell.model
    m.geom_rgba[:] = rgba
    m.geom_size[:] = size
    m.geom_rbound[:] = rbound


def _save_motion(motion) -> tuple:
    cin = motion._clock_in
    return (tuple(cin.current_position), tuple(cin.current_velocity), tuple(cin.current_acceleration),
            tuple(cin.target_velocity), motion._clock_out.time)


def _load_motion(motion, saved) -> None:
    from ruckig import InputParameter, OutputParameter, Ruckig

    cin = motion._clock_in
    pos, vel, acc, target, time = saved
    cin.current_position, cin.current_velocity = list(pos), list(vel)
    cin.current_acceleration, cin.target_velocity = list(acc), list(target)
    # Ruckig plans again only when its input changed, else it follows its last plan: a fresh generator is
    # given the source's last plan (its input, JointMotion._clock_calc) and the time along it.
    clock, out = Ruckig(1, motion.dt), OutputParameter(1)
    if motion._clock_calc is not None:
        p0, v0, a0, t0 = motion._clock_calc
        inp = InputParameter(1)
        inp.control_interface = cin.control_interface
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = cin.max_velocity, cin.max_acceleration, cin.max_jerk
        inp.target_acceleration = cin.target_acceleration
        inp.current_position, inp.current_velocity, inp.current_acceleration = [p0], [v0], [a0]
        inp.target_velocity = [t0]
        clock.update(inp, out)  # the same plan as the source's
        # Ruckig keeps the state it last gave as its input-to-compare; one more cycle along the plan, ending at
        # the source's time exactly, leaves it where the source's stands (t0 + dt == time, to the last bit).
        out.pass_to_input(inp)
        out.time = _time_before(time, motion.dt)
        clock.update(inp, out)
    motion._clock, motion._clock_out = clock, out


def _time_before(time: float, dt: float) -> float:
    """A ``t0`` with ``t0 + dt == time`` in floating point (the source reached ``time`` by such a sum)."""
    import math

    t0 = time - dt
    for _ in range(64):
        s = t0 + dt
        if s == time:
            return t0
        t0 = math.nextafter(t0, -math.inf if s > time else math.inf)
    return time - dt


def _save_bus(bus) -> list:
    q = getattr(bus, "queue", None)
    return [] if q is None else list(q.queue)  # frames sent, not yet received (python-can's VirtualBus)


def _load_bus(bus, frames) -> None:
    q = getattr(bus, "queue", None)
    if q is None:
        return
    with q.mutex:
        q.queue.clear()
        q.queue.extend(frames)


def _save_rng(rng) -> dict:
    return rng.bit_generator.state


def _load_rng(rng, state) -> None:
    rng.bit_generator.state = state


def _save_fmu(fmu) -> bytes:
    return fmu.serialize()


def _load_fmu(fmu, data: bytes) -> None:
    state = fmu.deserialize(data)
    try:
        fmu.set_state(state)
    finally:
        fmu.release_state(state)


def _save_planner(planner) -> Any:
    return planner.snapshot()


def _load_planner(planner, state) -> None:
    planner.restore(state)


FMU_STRUCTURE = ("path", "instance_name", "model_description", "_unzipdir", "_cleanup", "_slave", "_callbacks",
                 "_c", "_cp", "_closed", "_initialized")
TRACK_STRUCTURE = ("track", "path", "dwell_radius", "still_speed", "safety_range", "_times", "_hand", "_cols",
                   "_closed")


def twin_context(twin) -> Context:
    """The parts of a :class:`twin.core.orchestrator.Twin` and what of each is run state."""
    from planner.base import can_fork

    ctx = Context()
    product = twin.product
    ctx.share([twin.scenario, twin.cfg, product, product.cell, *product.tasks, twin.robot.kin, twin.robot.cell.model,
               *([twin.predictor] if twin.predictor is not None else [])])
    ctx.add("master", twin, Part(keys=("n", "_executed", "_skips", "_begun")))
    ctx.add("rng", twin.rng, Part(save=_save_rng, load=_load_rng))
    ctx.add("ledger", twin.state, Part(keys=fields_of(twin.state, exclude=("product",))))
    m = twin.metrics
    ctx.add("metrics", m, Part(keys=fields_of(m, exclude=("scenario", "planner", "predictor", "seed", "h")),
                               shallow=("assignments", "rounds", "violations", "prediction_error")))
    # The human: the component's view of it, and the model behind it.
    h = twin.human
    ctx.hold("human", h)
    fmu = h.fmu
    if callable(getattr(fmu, "serialize", None)) and callable(getattr(fmu, "deserialize", None)):
        ctx.add("fmu", fmu, Part(keys=("input_version",), save=_save_fmu, load=_load_fmu))
    elif type(fmu).__name__ == "TrackHuman":
        ctx.add("fmu", fmu, Part(keys=fields_of(fmu, exclude=TRACK_STRUCTURE)))
    else:
        ctx.add("fmu", fmu, Part(save=_refuse(f"the human ({type(fmu).__name__}) has no state to save: "
                                              "a run with it cannot be forked")))
    # The robot: MuJoCo's data, the proximity queries' coherent bounds, the executor and its motion.
    cell = twin.robot.cell
    ctx.add("physics", cell, Part(keys=("_steps", "active_task"), save=_save_mujoco, load=_load_mujoco))
    ctx.add("proximity", cell.proximity, Part(keys=(
        "queries", "body", "_raw", "_ab", "_a", "_b", "_centre", "_diff", "_half", "_finite", "_hand", "_posed", "_prev",
        "_base", "_odo_h", "_odo_r", "_last_pair", "_last_hand", "_radius")))
    ctx.hold("robot", twin.robot)
    ex = twin.robot.executor
    ctx.add("executor", ex, Part(keys=("_phase", "_task", "_tool", "_q_approach", "_line", "_outcome",
                                       "_tool_outcome")))
    # A plan writes a fresh Trajectory (JointMotion.plan), so the snapshot may share the one in force.
    mo = ex.motion
    ctx.add("motion", mo, Part(refs=("_traj", "_traj1"), keys=("_spline", "_duration", "_q_goal", "_q_start", "_planned",
                                     "_s", "_last", "_speed_of", "_speed", "_clock_calc"), save=_save_motion, load=_load_motion))
    # The CAN link: both nodes' state and the frames on the wire between two exchanges.
    link = twin.link
    ctx.hold("link", link)
    ctx.add("driver", link.driver, Part(keys=(
        "stats", "last_status", "last_heartbeat", "_seq", "_job", "_t_alive", "_t_any_heartbeat", "_ping_seq",
        "_ping_reply", "_drained", "tx_count"), shallow=("frames",)))
    ctx.add("bus", link.bus, Part(save=_save_bus, load=_load_bus))
    if link.emulator is not None:
        ctx.add("emulator", link.emulator, Part(keys=(
            "stats", "_fault_rng", "_screws", "_attempts", "_engaged", "_seized", "_n", "_last_status_k", "_last_hb_k",
            "_delayed", "_frozen", "state", "fault", "enabled", "torque_nm", "speed_rpm", "angle_deg", "alive",
            "_last_seq", "_n_last_cmd", "_job"), shallow=("frames",)))
        ctx.add("emulator_bus", link.emu_bus, Part(save=_save_bus, load=_load_bus))
    else:
        ctx.add("emulator", link, Part(save=_refuse("the screwdriver emulator runs in another process "
                                                    "(--external-emulator): its state cannot be saved")))
    # Safety, liveness and the recorder's position.
    ctx.hold("safety", twin.safety)
    ctx.add("monitor", twin.safety.monitor, Part(keys=fields_of(twin.safety.monitor)))
    lv = twin.liveness
    ctx.hold("liveness", lv)
    ctx.hold("watchdog", lv.watchdog)
    ctx.hold("ladder", lv.ladder)
    ctx.hold("recording", twin.recording)
    # The planner, through its own snapshot (planner.base.PlannerBase); its predictor is stateless.
    if can_fork(twin.planner):
        ctx.add("planner", twin.planner, Part(save=_save_planner, load=_load_planner, deep=True))
    else:
        ctx.add("planner", twin.planner, Part(save=_refuse(
            f"planner {twin.cfg.planner}: it has no snapshot()/restore() (planner.base.Planner), so a run "
            "with it cannot be forked")))
    return ctx


def _refuse(why: str) -> Callable[[Any], Any]:
    def save(_obj: Any) -> Any:
        raise ForkError(why)
    return save
