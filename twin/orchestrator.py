"""The co-simulation master: MuJoCo cell, human FMU and CAN screwdriver on one clock.

The twin is a wired diagram of components (:mod:`twin.components`, wired and checked by
:mod:`twin.diagram`): ``human`` (the FMU), ``robot`` (cell, executor, motion), ``screwdriver`` (the
CAN link), ``safety`` (SSM and the safety range in force), ``round`` (planner and predictor),
``recording`` (the sinks' payloads and rates) and ``liveness`` (watchdog, step-aside, deadlock).
:class:`Twin` owns the run's state (:class:`twin.components.state.RunState`) and moves values
along the wires.

Time is an integer macro-step counter ``n`` with ``t = n * h`` (default h = 10 ms). One macro
step, in this order:

1. **Round** -- if a worker is free (both, in a sequential cell) and tasks remain, the twin builds a
   ``CellState`` from the components' outputs at ``t``, runs the predictor and the planner, and
   dispatches the decision: robot => IK => Ruckig => (tool action: the CAN screwdriver for screws, a
   removal model for parts); human => FMU inputs.
2. **Human** -- the FMU gets the robot tool position at ``t`` and does ``doStep(t, h)``. The tool
   position it sees is therefore one macro step old by the time the FMU reaches ``t + h`` -- the
   usual Jacobi coupling of a co-simulation. It is harmless here because the human model only uses it
   to choose a stand-by direction (000 Sec. III-A), on a scale of seconds.
3. **Robot** -- ``h / 2 ms`` MuJoCo substeps under the speed override the safety monitor set at the
   end of the previous step (one step old: the monitor's reaction time T_r covers it).
4. **CAN** -- driver and emulator exchange the frames due at ``t + h``.
5. **Safety** -- hand (FMU at ``t + h``) vs tool (MuJoCo at ``t + h``): the monitor sets the override
   for the next step and reports stops and violations.
6. **Outcomes** -- the FMU's ``tasks_done`` counter and the robot executor's outcome end tasks; a
   failure returns the task to the pool and reaches the planner through ``observe``.
7. **Record** -- on the frame and /human ticks, samples go to the sinks.
8. **Liveness** -- the progress watchdog; a stall climbs the step-aside / re-plan / deadlock ladder.

**Event-driven.** The list above is one lock-step macro step (``TwinConfig.lockstep``, ``twin run
--lockstep``: the reference). By default each component is stepped only when it has something to
do, and each tells the master until when it is quiet (``quiet_until``): a resting hand is not
stepped (one long ``doStep`` up to the FMU's ``next_event_s``), an arm holding its pose at rest has
no substeps, CAN frames are exchanged when one is due, and stretches where every component is quiet
are skipped in one go (:meth:`Twin._quiet_steps`, :meth:`Twin._skip`) up to the earliest of their
times, never past it: decisions happen at the same simulated times as in lock-step.
docs/ARCHITECTURE.md draws the components, their ports and rates.

The orchestrator owns every seeded generator (human noise through the FMU's ``seed`` parameter,
screwdriver breakaway torques, part removal failures, the planner's seed), so the same scenario,
planner and seed give the same decisions, KPIs and log payloads.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner import rules
from planner.base import excluded_tasks
from planner.domain import Assignment, CellState, Failure, Product, Task, WorkerState
from planner.domain import TaskBlocked as PlannerTaskBlocked
from planner.domain import TaskDone as PlannerTaskDone
from planner.domain import TaskFailed as PlannerTaskFailed
from planner.registry import make as make_planner
from planner.rules import Violation, ViolationKind
from twin import events as ev
from twin.components.clock import clock as _clock
from twin.components.human import HumanComponent
from twin.components.liveness import Liveness
from twin.components.recording import RecordingComponent
from twin.components.robot import RobotComponent
from twin.components.round import PlannerRound
from twin.components.safety import SafetyComponent
from twin.components.screwdriver import EmulatorUnavailable, ScrewdriverLink, TwinError
from twin.components.state import Active, RunState
from twin.config import TwinConfig  # noqa: F401 - re-exported: the twin's configuration
from twin.context import Context, ForkError, Snapshot
from twin.metrics import WALL_CLOCK_KEYS, RunMetrics, deterministic_view
from twin.safety import SafetyMonitor, SSMConfig  # noqa: F401
from twin.scenario import Scenario

__all__ = ["EmulatorUnavailable", "Twin", "TwinConfig", "TwinError", "VETO_HOLD_S"]

# Simulated seconds a vetoed pairing stays out of the rounds when nothing else changes (twin/live/session.py).
VETO_HOLD_S = 5.0

# What Twin._tick returns where the run pauses for its caller (not an end reason).
PAUSED = "paused"


@dataclass(frozen=True)
class Forced:
    """A decision a what-if imposes on one round: ``assignments`` replace the planner's (``merge``: only
    for the workers they name, the planner deciding for the others)."""

    assignments: tuple[Assignment, ...]
    merge: bool = False


class Twin:
    """One co-simulated run. ``run()`` returns the summary; files land in ``out_dir``."""

    def __init__(self, scenario: Scenario, config: TwinConfig, out_dir: Path | None = None,
                 run_id: str | None = None, *, components: dict[str, Any] | None = None,
                 sinks: list[Any] | None = None):
        """``components`` replaces built-in components by name (``human``, ``planner``, ``predictor``); an
        injected human must offer the FMU adapter's ports (see ``twin.diagram``). ``sinks`` are extra
        recorder sinks (objects), next to those ``config.sinks`` names."""
        from twin.scenario import with_cell

        if config.mode:
            scenario = with_cell(scenario, mode=config.mode)
        self.scenario = scenario
        self.product: Product = scenario.product
        self.cfg = config
        self.h = config.macro_step
        self.run_id = run_id or f"{scenario.name}-{config.planner}-s{config.seed}"
        self.out_dir = Path(out_dir) if out_dir else None
        self.rng = np.random.default_rng([config.seed, 0x7417])
        injected = dict(components or {})
        unknown = set(injected) - {"human", "planner", "predictor"}
        if unknown:
            raise TwinError(f"components: cannot replace {', '.join(sorted(unknown))} "
                            "(replaceable: human, planner, predictor)")
        self._extra_sinks = list(sinks or [])
        # Predictor and planner first: a bad plan file or predictor fails before anything is started. One
        # predictor instance serves the planner and the twin's own forecast, so the logged prediction
        # error describes the predictor the planner used.
        self.predictor = injected["predictor"] if "predictor" in injected else self._make_predictor()
        self.planner = injected.get("planner") or make_planner(config.planner)
        pcfg = {"seed": config.seed, "predictor": config.predictor, **config.planner_config}
        if self.predictor is not None:
            pcfg["predictor_instance"] = self.predictor
        self.planner.reset(self.product, pcfg)
        self._wants_twin = callable(getattr(self.planner, "attach_twin", None))  # a planner that looks ahead
        self.rounds = PlannerRound(self.planner, self.predictor, self.product, config.planner, config.predictor)
        self.link: ScrewdriverLink | None = None
        self.human: HumanComponent | None = None
        try:
            self._build_components(injected.get("human"))
        except BaseException:
            self._release()  # an interrupt or refusal while building leaves no open bus or FMU behind
            raise
        self.safety = SafetyComponent(config.ssm, self.product.cell)
        self.metrics = RunMetrics(scenario.name, config.planner, config.predictor, config.seed, self.h)
        self.recorder = None
        # Human-on-the-loop (twin.live.Supervision): paces and pauses the loop, gates every decision.
        self.supervisor = None
        self._port = None  # what the supervisor acts through (attach_supervisor)
        self.setup_s = 0.0
        self._estimate_s = 120.0
        self._executed = self._skips = 0  # macro steps run one by one, stretches skipped in one go
        self.n = 0  # the macro step the loop stands at (t = n * h)
        self._begun = False
        # Where the run pauses for its caller (twin.whatif), and the decisions it is told to take.
        self.pause_at_round: int | None = None
        self.pause_at_step: int | None = None
        self.forced: dict[int, Forced] = {}
        self.keep_round_snapshot = False  # a snapshot before every round (the supervisor's what-if)
        self.round_snapshot: Snapshot | None = None
        self._context: Context | None = None  # built at the first snapshot
        self.prefix: tuple = ()
        self._branch: Twin | None = None  # the reused branch twin of this run's what-ifs (branch_twin)
        self.keep_open = False  # a finished run keeps its FMU and buses for rearm (sweeps, what-if)
        self._closed = False
        self._summary: dict[str, Any] | None = None
        self._disk_full: OSError | None = None
        self.can_log = None
        self._stop_signal: int | None = None  # a SIGINT/SIGTERM deferred to the next check (_interrupts_deferred)
        self._raise_now = False
        self._cpu0: float | None = None
        self.cpu_s = 0.0  # what a fork's sinks hear first (twin.recorder.memory.MemorySink.mark)
        self.state = RunState.start(self.product, config.failure_cap)
        self.robot.safety = self.safety
        self.liveness = Liveness(self.state, self.human, self.robot, self.safety, timeout_s=config.watchdog_s,
                                 planner_id=config.planner, h=self.h, emit=self._emit,
                                 facing=scenario.operator.facing)
        self.recording = RecordingComponent(None, config, self.human, self.robot, self.safety, self.state,
                                            extra_sinks=self._extra_sinks)
        try:
            self.diagram = self._wire()
        except BaseException:
            self._release()  # a misfit component leaves no open bus or FMU behind either
            raise
        if self._wants_twin:
            from twin.whatif import BranchOffer

            self.planner.attach_twin(BranchOffer(self))
            self.keep_round_snapshot = True  # its rounds fork the run from the snapshot before them
        # Asked in this order for the first step each needs; the cheapest answers first.
        self._stepped = [self.diagram.systems[k] for k in ("screwdriver", "human", "robot", "liveness")]

    # -- what callers reach into a run for (the live supervisor, tests) ------------------------------
    cell = property(lambda self: self.robot.cell)
    monitor = property(lambda self: self.safety.monitor)
    watchdog = property(lambda self: self.liveness.watchdog)
    hand = property(lambda self: self.human.hand)
    done = property(lambda self: self.state.done)

    @property
    def sr_cell(self):
        """The safety ranges in force (a supervisor may change SR1/SR2 live); which one applies is the rule
        book's (planner.rules.safety_range), not the FMU's own output, so twin and planners agree."""
        return self.safety.sr_cell

    @sr_cell.setter
    def sr_cell(self, value) -> None:
        self.safety.sr_cell = value

    def attach_supervisor(self, supervisor):
        """A human on the loop (twin.live.Supervision): its hooks ``tick``, ``gate`` and ``finish`` get the narrow
        port (twin.components.port.SupervisorPort), which is returned, never the twin."""
        from twin.components.port import SupervisorPort

        self.supervisor = supervisor
        self._port = SupervisorPort(self)
        return self._port

    # -- the run's state (twin.context) ------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """The whole run's state at the macro step the loop stands at (twin.context lists what it holds).

        Raises:
            ForkError: a part cannot be saved (a planner without ``snapshot``, a human without FMU state).
        """
        return self._ctx().snapshot(self.n, _clock(self.n, self.h), self.state.round)

    def _ctx(self) -> Context:
        if self._context is None:
            from twin.context import twin_context

            self._context = twin_context(self)
        return self._context

    def restore(self, snap: Snapshot) -> None:
        """Put the run back where ``snap`` was taken (from this twin or one built from the same scenario and
        configuration); it then goes on exactly as the source did. The recorder is not rewound: what was
        written stays written."""
        self._ctx().restore(snap)
        self.forced.clear()
        self.pause_at_round = self.pause_at_step = None

    def fork(self, snap: Snapshot | None = None, *, out_dir: Path | None = None, sinks: list[Any] | None = None,
             config: TwinConfig | None = None, planner=None, prefix: tuple = (), run_id: str | None = None) -> Twin:
        """A new twin of the same scenario, restored to ``snap`` (default: now). It records to its own sinks
        (files in ``out_dir``, or ``sinks``), or to none; ``prefix`` (a MemorySink's mark) is what its sinks
        hear first, so its files hold the whole timeline. ``config`` must describe the same run (a fork may
        change only what is recorded); ``planner`` replaces the planner with an object whose state fits the
        snapshot (the base of a planner that looks ahead)."""
        snap = self.snapshot() if snap is None else snap
        components = {"predictor": self.predictor}
        if planner is not None:
            components["planner"] = planner
        branch = Twin(self.scenario, config or self.cfg, out_dir, run_id=run_id or f"{self.run_id}-fork",
                      components=components, sinks=sinks)
        branch.prefix = tuple(prefix)
        branch.restore(snap)
        return branch

    def branch_twin(self, snap: Snapshot) -> Twin:
        """One branch twin, built at the first what-if of this run and restored for every later one
        (twin.whatif.branch_kpis): recording off, the planner's base where it looks ahead."""
        if self._branch is None:
            base = getattr(self.planner, "branch_planner", None)
            planner = base() if callable(base) else None
            cfg = replace(self.cfg, logging=False, realtime=False)
            if planner is not None:
                cfg = replace(cfg, planner=planner.id, planner_config=self.planner.branch_config())
            self._branch = self.fork(snap, config=cfg, planner=planner, run_id=f"{self.run_id}-branch")
        return self._branch

    def use_planner(self, planner_id: str, params: dict[str, Any]) -> None:
        """Decide from now on with another planner (a what-if's branch): it is reset on the product and hears
        the outcomes so far, as it would have, in their order."""
        self._install_planner(planner_id, params)
        p = self.planner
        for a in self.metrics.assignments:
            if a["outcome"] == "done":
                p.observe(PlannerTaskDone(a["task"], a["worker"], a["end_s"]))
            else:
                p.observe(PlannerTaskFailed(a["task"], a["worker"], a["end_s"], a.get("reason", "failed")))

    def remaining_estimate(self) -> float:
        """A kinematic estimate of the time the tasks not yet done still need (s): each at its faster able
        worker, shared by the two workers of a parallel cell. The horizon of a cut-short branch adds it, so
        branches cut at the same horizon compare on the work they leave."""
        from planner.rules import may_do

        cell = self.product.cell
        left = 0.0
        for tid in self.state.remaining:
            task = self.product.task(tid)
            times = [t for w, t in (("human", task.human_time), ("robot", task.robot_time)) if may_do(w, task, cell)]
            left += min(times) if times else 0.0
        return left / (2.0 if cell.mode == "parallel" else 1.0)

    def close(self) -> None:
        """Release the FMU and the buses (and the branch twin of this run's what-ifs); the twin is done."""
        if self._branch is not None:
            self._branch.close()
            self._branch = None
        self._release()
        self._closed = True

    def rearm(self, snap: Snapshot, *, out_dir: Path | None = None, run_id: str | None = None,
              sinks: list[Any] | None = None, prefix: tuple = (), planner: str | None = None,
              planner_config: dict[str, Any] | None = None, logging: bool | None = None,
              rerun: bool | None = None) -> Twin:
        """Make this twin (kept open: ``keep_open``) run again from ``snap``, one of its own snapshots -- the one
        taken before its first step for the next episode of a sweep, a fork point for a what-if's branch --
        instead of building another. It records afresh (``out_dir``, ``sinks``, ``prefix``); ``planner`` decides
        instead of the snapshot's planner, reset as a new twin would reset it; ``logging``/``rerun`` change what
        is written. The run then is the one a newly built twin would give (tests/twin/test_fork.py)."""
        if self._closed:
            raise ForkError("rearm: the twin was closed (its FMU and buses are released)")
        self.cfg = replace(self.cfg, logging=self.cfg.logging if logging is None else logging,
                           rerun=self.cfg.rerun if rerun is None else rerun)
        if planner is not None:
            self._ctx().restore(snap, skip=("planner",))
            self._install_planner(planner, planner_config or {})
        else:
            self._ctx().restore(snap)
        self.forced.clear()
        self.pause_at_round = self.pause_at_step = None
        self.round_snapshot = None
        self._summary = self._disk_full = None
        self.recorder = self.recording.recorder = None
        self.can_log = None
        self.out_dir = Path(out_dir) if out_dir else None
        self.run_id = run_id or self.run_id
        self._extra_sinks = self.recording.extra_sinks = list(sinks or [])
        self.prefix = tuple(prefix)
        self.setup_s = 0.0
        return self

    def _install_planner(self, planner_id: str, params: dict[str, Any]) -> None:
        """A new planner, reset as the constructor resets one (seed, predictor, its configuration)."""
        p = make_planner(planner_id)
        pcfg = {"seed": self.cfg.seed, "predictor": self.cfg.predictor, **params}
        if self.predictor is not None:
            pcfg["predictor_instance"] = self.predictor
        p.reset(self.product, pcfg)
        self.cfg = replace(self.cfg, planner=planner_id, planner_config=dict(params))
        self.planner = self.rounds.planner = p
        self.rounds.planner_id = self.metrics.planner = planner_id
        self._context = None  # the planner part is another object now
        self._wants_twin = callable(getattr(p, "attach_twin", None))
        self.keep_round_snapshot = self._wants_twin
        if self._wants_twin:
            from twin.whatif import BranchOffer

            p.attach_twin(BranchOffer(self))

    # -- wiring -------------------------------------------------------------------------
    def _wire(self):
        """The checked diagram of this run's components (``twin.diagram``); raises TwinError on a misfit."""
        from twin.diagram import WiringError, build_twin_diagram

        systems = {"human": self.human, "robot": self.robot, "screwdriver": self.link, "safety": self.safety,
                   "round": self.rounds, "recorder": self.recording, "liveness": self.liveness}
        try:
            return build_twin_diagram(systems)
        except WiringError as exc:
            raise TwinError(f"wiring: {exc}") from exc

    def _release(self) -> None:
        if self.link is not None:
            self.link.close()
        if self.human is not None:
            self.human.terminate()

    def _build_components(self, human=None) -> None:
        from twin.cell.checks import check_reachability
        from twin.cell.kinematics import Kinematics
        from twin.cell.scene import Cell

        product = self.product
        cell = Cell(product)
        kin = Kinematics(product.cell.robot_base)
        problems = check_reachability(product, kin)
        if human is None:
            from twin.cell.checks import check_operator_reach

            problems += check_operator_reach(self.scenario)
        if problems:
            raise TwinError("; ".join(problems))
        self.human = HumanComponent(human if human is not None else self._make_human(), self.h, self.cfg.lockstep)
        from twin import body as bodymod

        cell.proximity.set_radii(bodymod.radii(self.scenario.operator.stature))
        self.robot = RobotComponent(cell, kin, seed=int(self.cfg.seed), h=self.h, lockstep=self.cfg.lockstep)
        self.link = ScrewdriverLink(self.cfg, int(self.cfg.seed))
        from twin.predictor_data import standby_hint  # the same formula that labels the CNN's training data

        self._standby_hint = standby_hint  # imported at setup (it pulls in the image renderer)

    def _make_human(self):
        from twin import shadow
        from twin.human_fmu import HumanFMU, fmu_path

        c = self.product.cell
        if self.scenario.operator.track is not None:  # a recorded body track (twin.shadow), not the FMU
            human = shadow.scenario_human(self.scenario, c)
        else:
            human = HumanFMU(fmu_path(), instance_name="human", parameters={
                "hand_speed": c.hand_speed, "x0": c.human_start[0], "y0": c.human_start[1], "z0": c.human_start[2],
                "sr1": c.sr1, "sr2": c.sr2, "comfort_distance": c.comfort_distance, "seed": int(self.cfg.seed),
                **self.scenario.operator.fmu_parameters(c),
            })
        record = self.cfg.record_body
        return shadow.RecordingHuman(human, record) if record else human  # --record-body FILE.csv

    def _make_predictor(self):
        from planner.predictor import PredictorError, make_predictor

        options = (self.cfg.planner_config or {}).get("predictor_config") or {}
        if self.cfg.predictor in (None, "", "none"):
            if options:
                raise PredictorError("-P predictor_config: no predictor to configure (--predictor none); "
                                     "name one with --predictor")
            return None
        try:
            return make_predictor(self.cfg.predictor, self.product, {**options, "seed": self.cfg.seed})
        except (OSError, RuntimeError) as exc:
            raise PredictorError(f"--predictor {self.cfg.predictor}: failed to load: {exc}") from None

    # -- the run ------------------------------------------------------------------------
    def run(self, progress: Callable[[float, float], None] | None = None,
            on_pause: Callable[[Twin], None] | None = None) -> dict[str, Any]:
        """Run to the end (or ``max_sim_time``); always closes the logs and writes ``summary.json``.

        ``progress(t, estimate)`` is called about once per simulated second. ``on_pause(twin)`` is called
        where the run pauses (:attr:`pause_at_round`, :attr:`pause_at_step`): it may take a snapshot, set
        the next pause or force a decision; the run then goes on.
        """
        from twin.runfolder import DiskFull, is_disk_full, signals_held, sigterm_as_interrupt

        interrupted = False
        reason = "finished"
        setup0 = time.perf_counter()
        wall0 = setup0
        # Everything from the first file opened is inside the try: an interrupt while the logs open still
        # closes what was opened and writes a summary marked interrupted.
        with sigterm_as_interrupt():
            try:
                with self._interrupts_deferred():
                    self._open_logs()
                    self.check_interrupt()
                    self._raise_now = True  # the estimate writes nothing: an interrupt may stop it at once
                    try:
                        self._estimate_s = self._estimate()
                    finally:
                        self._raise_now = False
                    # The real-time factor is the co-simulation's: from the first macro step to the closed logs.
                    # Opening the logs (imports, the URDF's meshes into the .rrd) is start-up, reported as setup_s.
                    self.setup_s = time.perf_counter() - setup0
                    wall0 = time.perf_counter()
                    self._cpu0 = time.process_time()  # CPU seconds of the co-simulation (twin bench reports them)
                    reason = self._loop(progress, on_pause)
            except KeyboardInterrupt:
                interrupted = True
                reason = "interrupted"
            except BaseException as exc:
                interrupted = True
                full = is_disk_full(exc)
                reason = (f"incomplete: disk full ({getattr(exc, 'strerror', None) or exc})" if full
                          else f"error: {type(exc).__name__}: {exc}")
                with signals_held():
                    try:
                        self._finish(wall0, interrupted, reason)
                    except OSError as exc2:
                        if not (full and is_disk_full(exc2)):
                            raise
                if full:
                    raise DiskFull(f"disk full while recording ({getattr(exc, 'strerror', None) or exc}); what was "
                                   "written stays readable, the summary is marked incomplete") from None
                raise
        with signals_held():
            summary = self._finish(wall0, interrupted, reason)
        if self._disk_full is not None:
            raise DiskFull(f"disk full while closing the logs ({self._disk_full.strerror or self._disk_full}); what "
                           "was written stays readable, the summary is marked incomplete")
        return summary

    @contextlib.contextmanager
    def _interrupts_deferred(self):
        """SIGINT/SIGTERM while the logs open and during the loop take effect at the next check
        (:meth:`check_interrupt`: after the logs are open, every macro step), never inside a write: a
        KeyboardInterrupt raised in the middle of the MCAP header or of a record would cut it in half."""
        self._stop_signal = None
        self._raise_now = False
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def defer(signum, frame) -> None:  # noqa: ARG001
            self._stop_signal = signum
            if self._raise_now:
                raise KeyboardInterrupt

        old = {sig: signal.signal(sig, defer) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)

    def check_interrupt(self) -> None:
        """Raise the deferred interrupt, at a point where nothing is half written (the loop, a supervisor's wait)."""
        if self._stop_signal is not None:
            raise KeyboardInterrupt


    def _loop(self, progress, on_pause=None) -> str:
        self._begin()
        estimate = self._estimate_s
        next_progress = self.n
        while True:
            reason = self._tick()
            if reason is PAUSED:
                if on_pause is not None:
                    on_pause(self)
                continue
            if reason is not None:
                return reason
            if progress is not None and self.n >= next_progress:
                progress(self.n * self.h, estimate)
                next_progress = self.n + int(round(1.0 / self.h))

    def _begin(self) -> None:
        """The run's first instant: RunStarted, the FMU's outputs after initialisation, the realtime anchor."""
        product = self.product
        self._max_steps = int(round(self.cfg.max_sim_time / self.h))
        self._realtime = self.cfg.external_emulator if self.cfg.realtime is None else self.cfg.realtime
        self._wall_anchor = time.perf_counter() - self.n * self.h
        if self.n == 0 and not self._begun:
            self._emit(0.0, ev.RunStarted(self.run_id, self.scenario.name, self.cfg.planner, self.cfg.predictor,
                                          self.cfg.seed, self.h, product.cell.mode))
            self.human.start()
        self._begun = True

    def _tick(self) -> str | None:
        """One turn of the loop at macro step ``self.n``: the end checks, a round when one is due, then one
        macro step or a skipped stretch. Returns the end reason, or None to go on."""
        self.check_interrupt()
        h, s = self.h, self.state
        n = self.n
        t = _clock(n, h)
        if self._realtime:
            # Another process answers on the wall clock: never run ahead of it.
            ahead = t - (time.perf_counter() - self._wall_anchor)
            if ahead > 0:
                time.sleep(ahead)
        if not any(s.active.values()) and rules.nothing_left(
                self.product, s.remaining, s.done, excluded=excluded_tasks(self.planner) if s.remaining else (),
                blocked_tasks=s.cap.tasks):
            s.makespan = t
            return "blocked" if s.cap.tasks else "finished"
        if n >= self._max_steps:
            return f"max_sim_time {self.cfg.max_sim_time} s reached"
        if self.pause_at_step is not None and n >= self.pause_at_step:
            self.pause_at_step = None
            return PAUSED  # before anything of step n: resuming runs this turn from its start
        held = self.supervisor is not None and self.supervisor.tick(self._port, t)
        if s.vetoed and t >= min(s.vetoed.values()) + VETO_HOLD_S - 1e-9:
            s.vetoed.clear()  # ask again: the hand may have moved on
            s.need_round = True
        if held:
            self.safety.override = 0.0  # paused by the supervisor: the robot holds, no round starts
        if s.need_round and s.free_workers() and s.remaining and not held:
            if self.pause_at_round is not None and s.round + 1 >= self.pause_at_round:
                self.pause_at_round = None
                return PAUSED
            if self.keep_round_snapshot:
                self.round_snapshot = self.snapshot()  # what a what-if of this round's decision forks from
            self.human.sync(t, self.robot.tcp())  # the FMU reaches t with its old inputs before a decision
            self._round(t)
        k = 0 if self.cfg.lockstep else self._quiet_steps(n, self._max_steps)
        if k:
            self._skip(n, k)
            self.n = n + k
        else:
            self._step(n)
            self.n = n + 1
        return s.stop_reason

    # -- event-driven stepping ---------------------------------------------------------
    def _quiet_steps(self, n: int, max_steps: int) -> int:
        """How many macro steps from ``n`` on change nothing but clocks: no task starts or ends, no decision is
        due, and every stepped component of the diagram (human, robot, screwdriver, liveness) answers that
        the first step it needs lies further on (``next_step``). The master skips to the earliest of them in
        one go, so decisions happen at the same simulated times as in lock-step."""
        s = self.state
        if self.supervisor is not None or s.task_event or s.stop_reason is not None:
            return 0
        end = max_steps
        for component in self._stepped:
            end = min(end, component.next_step(n))
            if end <= n:
                return 0
        return end - n

    def _skip(self, n: int, k: int) -> None:
        """Macro steps ``n .. n + k - 1`` in one go: the monitor and the KPIs see k steps of an unchanged
        cell, the CAN link exchanges the frames due meanwhile, the recorder writes one frame if the last
        change is not on record yet."""
        h = self.h
        t1 = _clock(n + 1, h)
        hout = self.human.out
        hand = self.human.hand
        tcp = self.robot.tcp()
        v_r = self.robot.tcp_speed()
        hand_sep = float(math.dist(hand, tuple(tcp)))
        status = self._safety(t1, self._measure(), hand_sep)
        if k > 1 and status.stopped:
            self.safety.count_stopped(k - 1)
        self.metrics.step_many(k, status, hand_sep, self.safety.sr_now, self.state.idle())
        self.liveness.after_skip(t1, hand, tcp)
        count, frames = self.link.exchange_between(n, n + k, h, self.recording.on)
        self.metrics.can_frames += count
        self.recording.after_skip(n, k, h, hout, tcp, v_r, status, frames)
        self._skips += 1

    # -- one macro step -----------------------------------------------------------------
    def _step(self, n: int) -> None:
        h = self.h
        s = self.state
        self._executed += 1
        t1 = _clock(n + 1, h)
        robot = self.robot
        # 2. human, seeing the tool where it is at t (one step old at t + h).
        before = self.human.hand
        hout = self.human.step(n, robot.tcp())
        hand = self.human.hand
        moved = math.dist(hand, before)
        self.cell.set_hand(np.asarray(hand), self.safety_range())  # the hand's safety-range sphere
        # 3.-4. robot substeps with last step's override, then the CAN exchange at t + h.
        robot_outcome = robot.advance(n, self.safety.override, s.active["robot"] is not None)
        if self.link.due(t1):
            count, frames = self.link.exchange(t1, self.recording.on)
            self.metrics.can_frames += count
        else:
            frames = []
        tcp = robot.tcp()
        v_r = robot.tcp_speed()
        # 5. safety: the whole body against the whole robot (and the hand's point, for its safety range)
        hand_sep = float(math.dist(hand, tuple(tcp)))
        status = self._safety(t1, self._measure(), hand_sep)
        # Interpenetration counts while the robot's point at the pair moves faster than the monitor's standstill
        # tolerance: a robot stopped for the body that still creeps to rest is the operator walking into it.
        moving = self.safety.separation.v_r > self.safety.monitor.config.stop_speed_tol
        self.metrics.step(status, hand_sep, self.safety.sr_now, s.idle(), moved, moving)
        self.liveness.clear_the_way(_clock(self.metrics.steps, h))
        # 6. outcomes
        if hout.tasks_done > s.tasks_done_seen:
            s.tasks_done_seen = hout.tasks_done
            # Drop the command so the next task is a rising edge even at the same target.
            self.human.release()
            self._end_task("human", t1, "done", {})
            # The operator picks the stand-by point the moment the work ends (FMU standby_*); it is
            # what the predictor forecast (000 Sec. III), even if the next order cuts the drift short.
            if s.pending_standby is not None:
                self._standby_reached(t1, hout)
        if robot_outcome is not None:
            outcome, detail = robot_outcome
            self._end_task("robot", t1, outcome, detail)
        # 7. record
        self.recording.after_step(n, h, hout, tcp, v_r, status, frames)
        # 8. liveness (twin.watchdog)
        self.liveness.after_step(t1, hand, tcp, status.separation, status)
        s.task_event = False

    def safety_range(self) -> float:
        """The human's safety range in force now: 001 Eq. 1 as the rule book states it (SR2 while the
        human works on or heads to a rusted screw), with the ranges a supervisor may have changed."""
        return self.safety.safety_range(self.state.task_of("human"))

    def _measure(self):
        """The body and the arm as they are now, measured (twin.cell.proximity, via the safety component)."""
        h = self.human
        return self.safety.measure(self.cell, h.body, h.hand, h.body_version, self.state.active["robot"] is not None)

    def _safety(self, t1: float, sep, hand_sep: float):
        s = self.state
        status = self.safety.check(sep, s.task_of("human"), s.active["robot"] is not None)
        if status.stop_started or status.stop_ended:
            self._emit(t1, ev.ProtectiveStop(status.stopped, status.separation, status.stop_distance,
                                             status.human_part, status.robot_link))
        for kind, detail in status.violations:
            robot_task = s.active["robot"].task.id if s.active["robot"] is not None else None
            self._violation(Violation(kind, t1, robot_task, "robot", detail), status.separation,
                            pair=(status.human_part, status.robot_link))
        return status

    # -- rounds ------------------------------------------------------------------------
    def cell_state(self, t: float) -> CellState:
        """What a planner sees at ``t``: tasks, workers, failures, the pairings out of the rounds."""
        s = self.state
        tcp = tuple(float(x) for x in self.robot.tcp())
        workers = {}
        for w, pos in (("human", self.human.hand), ("robot", tcp)):
            a = s.active[w]
            workers[w] = WorkerState(busy=a is not None, position=tuple(pos), task=a.task.id if a else None)
        return CellState(
            t=t, done=frozenset(s.done), remaining=tuple(s.remaining), workers=workers,
            failures=tuple(s.failures), round=s.round, last_human_task=s.last_human_task,
            in_progress=tuple(a.task.id for a in s.active.values() if a is not None),
            blocked=frozenset(s.cap.pairs | s.stall_excluded | set(s.vetoed)),
        )

    def _round(self, t: float) -> None:
        s = self.state
        s.round += 1
        state = self.cell_state(t)
        free = state.free_workers()
        self._emit(t, ev.RoundStarted(s.round, list(state.remaining), sorted(s.done), free,
                                      list(state.workers["human"].position), list(state.workers["robot"].position),
                                      [f.task for f in s.failures]))
        r = self.rounds.decide(state, s.round, self.forced.pop(s.round, None))
        for v in r.violations:
            self._violation(v)
        s.last_refused = r.refused
        rec = r.record
        self.metrics.rounds.append({
            "round": s.round, "t_s": round(t, 6), "decision": rec.decision, "preview": rec.preview,
            "cost": rec.cost, "latency_ms": r.latency_ms, "predicted_human": r.predicted,
        })
        self._emit(t, rec)
        assignments, vetoed = self._supervisor_gate(r.assignments, state, t)
        for a in vetoed:
            pair = (a.task, a.worker)
            s.vetoed[pair] = t
            s.vetoes_since_event[pair] = s.vetoes_since_event.get(pair, 0) + 1
        for a in assignments:
            self._dispatch(a, t, r.predicted if a.worker == "human" else None, r.predicted_direction)
        # Until something changes (a task ends, a veto) there is nothing new to decide.
        s.need_round = bool(vetoed)

    def _supervisor_gate(self, assignments: list[Assignment], state: CellState,
                         t: float) -> tuple[list[Assignment], list[Assignment]]:
        """Pending decision -> supervisor -> (approved or reassigned, vetoed). A vetoed task stays in the pool
        and the planner hears the veto through ``observe``, as a failure of that worker."""
        if self.supervisor is None or not assignments:
            return assignments, []
        go, vetoed = self.supervisor.gate(self._port, assignments, state, t)
        for a in vetoed:
            self.state.failures.append(Failure(a.task, a.worker, "vetoed by the supervisor", t))  # type: ignore[arg-type]
            self.planner.observe(PlannerTaskFailed(a.task, a.worker, t, "vetoed by the supervisor"))  # type: ignore[arg-type]
        return go, vetoed

    def _violation(self, v: Violation, separation: float | None = None,
                   pair: tuple[str, str] | None = None) -> None:
        """One typed violation into the summary and the event stream (planner.rules.Violation); a safety
        violation names the pair (human part, robot link)."""
        record = v.to_json()
        if pair is not None:
            record["human_part"], record["robot_link"] = pair
        self.metrics.violations.append(record)
        if v.kind in UNSAFE_ASSIGNMENT_KINDS:
            self.metrics.unsafe_assignments += 1
        self._emit(v.t, ev.SafetyViolation(v.kind.value, v.detail, separation, v.task, v.worker,
                                           *(pair or (None, None))))

    def _dispatch(self, a: Assignment, t: float, predicted, predicted_dir) -> None:
        s = self.state
        task = self.product.task(a.task)
        s.remaining.remove(task.id)
        s.active[a.worker] = Active(task, a.worker, t, s.round)
        s.task_event = True
        s.task_state[task.id] = "active"
        self._emit(t, ev.TaskStarted(task.id, a.worker, s.round))
        if a.worker == "human":
            self.human.order(task, self._hint(task))
            s.pending_standby = {"task": task.id, "round": s.round, "predicted": predicted,
                                 "predicted_direction": predicted_dir}
        else:
            from twin.tool_actions import PartRemoval

            action = self.link.action(task, self.rng) if task.kind == "screw" else PartRemoval(task, self.rng)
            self.robot.start(task, action)

    def _hint(self, task: Task) -> tuple[float, float]:
        """000 Sec. III-A Case II: unit vector from the task toward the mean of the unfinished tasks."""
        others = [self.product.task(tid).position[:2] for tid in self.state.remaining if tid != task.id]
        return self._standby_hint(np.asarray(task.position[:2]), np.asarray(others).reshape(-1, 2))

    def _end_task(self, worker: str, t: float, outcome: str, detail: dict[str, Any]) -> None:
        s = self.state
        a = s.active[worker]
        if a is None:
            return
        s.active[worker] = None
        s.need_round = True
        s.task_event = True
        tid = a.task.id
        entry = {"task": tid, "worker": worker, "start_s": round(a.start_s, 6), "end_s": round(t, 6),
                 "outcome": "done" if outcome == "done" else "failed"}
        if outcome != "done":
            entry["reason"] = str(detail.get("reason", outcome))
        self.metrics.assignments.append(entry)
        if outcome == "done":
            s.done.add(tid)
            s.task_state[tid] = "done"
            self.cell.remove_task(tid)  # the screw or part visibly leaves the fixture
            if worker == "human":
                s.last_human_task = tid
            self._emit(t, ev.TaskFinished(tid, worker, a.start_s, detail))
            self.planner.observe(PlannerTaskDone(tid, worker, t))  # type: ignore[arg-type]
        else:
            s.task_state[tid] = "failed"
            s.fail_count[tid] = s.fail_count.get(tid, 0) + 1
            s.failures.append(Failure(tid, worker, str(detail.get("reason", outcome)), t))  # type: ignore[arg-type]
            reason = str(detail.get("reason", outcome))
            self._emit(t, ev.TaskFailedRecord(tid, worker, a.start_s, reason, detail))
            self.planner.observe(PlannerTaskFailed(tid, worker, t, reason))  # type: ignore[arg-type]
            pair_blocked, task_blocked = s.cap.failed(tid, worker)
            if task_blocked:
                s.task_state[tid] = "blocked"
            else:
                s.remaining.append(tid)
            if pair_blocked:
                who = None if task_blocked else worker
                self._emit(t, ev.TaskBlockedRecord(tid, who, s.cap.cap, reason))
                self.planner.observe(PlannerTaskBlocked(tid, who, t, s.cap.cap, reason))  # type: ignore[arg-type]

    def _standby_reached(self, t: float, hout) -> None:
        s = self.state
        p = s.pending_standby
        s.pending_standby = None
        actual = [hout.standby_x, hout.standby_y, hout.standby_z]
        err = math.dist(actual, p["predicted"]) if p["predicted"] is not None else None
        self.metrics.prediction_error.append({"round": p["round"], "task": p["task"],
                                              "error_m": None if err is None else round(err, 6)})
        self._emit(t, ev.StandbyObserved(p["task"], p["round"], [float(x) for x in actual], p["predicted"],
                                         err, getattr(hout, "standby_direction", None), p["predicted_direction"]))

    # -- recording ---------------------------------------------------------------------------
    def _open_logs(self) -> None:
        from twin.recorder import Recorder

        if self.out_dir:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._reserve_summary()
        if not (self.out_dir and self.cfg.logging):
            if self._extra_sinks:  # injected sinks hear the run even without files of our own
                self.recorder = self.recording.recorder = Recorder(list(self._extra_sinks))
                self.recorder.start(self.metadata())
                self._replay_prefix()
            return
        from twin import body as bodymod
        from twin.cell.description import URDF
        from twin.recorder import SinkContext, make_sink

        ctx = SinkContext(self.run_id, {t.id: t.position for t in self.product.tasks}, URDF,
                          serve=getattr(self.supervisor, "rerun_serve", None), scenery=self.cell.static_boxes(),
                          robot_base=self.product.cell.robot_base,
                          body_radii=bodymod.radii(self.scenario.operator.stature))
        # Each sink joins the recorder as soon as it exists, so whatever was opened gets closed.
        self.recorder = self.recording.recorder = Recorder(list(self._extra_sinks))
        for name in self.cfg.sink_names():
            self.recorder.sinks.append(make_sink(name, self.out_dir, ctx))
        self.can_log = self.link.open_log(self.out_dir / "can.log")
        self.recorder.start(self.metadata())
        self._replay_prefix()

    def _replay_prefix(self) -> None:
        """A fork's sinks first hear what the run it was forked from recorded up to the fork (twin.whatif)."""
        if self.prefix:
            from twin.recorder.memory import replay

            replay(self.prefix, self.recorder)

    # Room kept in summary.json from the start, so a disk that fills up still gets a summary marked incomplete.
    SUMMARY_RESERVE = 64 * 1024

    def _reserve_summary(self) -> None:
        placeholder = json.dumps({"run_id": self.run_id, "scenario": self.scenario.name, "finished": False,
                                  "interrupted": True, "incomplete": True, "end_reason": "running"})
        (self.out_dir / "summary.json").write_text(placeholder + " " * (self.SUMMARY_RESERVE - len(placeholder)))

    def _write_summary(self, summary: dict[str, Any]) -> None:
        """summary.json via a temporary file; on a full disk, a compact summary in the reserved room."""
        from twin.runfolder import is_disk_full

        self.out_dir.mkdir(parents=True, exist_ok=True)
        final = self.out_dir / "summary.json"
        tmp = self.out_dir / "summary.json.tmp"
        try:
            tmp.write_text(json.dumps(summary, indent=2, sort_keys=False))
            tmp.replace(final)
            return
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            if not (is_disk_full(exc) and final.exists()):
                raise
        compact = {k: v for k, v in summary.items() if not isinstance(v, (list, dict))}
        compact["incomplete"] = True
        text = json.dumps(compact).encode()
        if len(text) > final.stat().st_size:
            text = json.dumps({k: summary.get(k) for k in ("run_id", "scenario", "planner", "seed", "end_reason")}
                              | {"incomplete": True, "finished": False}).encode()
        with final.open("r+b") as fh:  # overwrites blocks it already holds: no new space needed
            fh.write(text)
            fh.truncate(len(text))

    def metadata(self) -> dict[str, dict[str, Any]]:
        cfg = asdict(self.cfg)
        return {
            # The file's name and content hash, never the machine's absolute path.
            "scenario": {"name": self.scenario.name, "file": self.scenario.path.name,
                         "sha256": _content_hash(self.scenario),
                         "toml": json.dumps(self.scenario.raw, sort_keys=True),
                         **_source(self.scenario),
                         "cell": json.dumps(asdict(self.product.cell), sort_keys=True)},
            "config": {"run_id": self.run_id, **{k: json.dumps(v, sort_keys=True) for k, v in cfg.items()}},
            # The body as capsules between /tf frames: enough for any tool to rebuild it and recompute distances.
            "human_body": self._human_body_metadata(),
        }

    def _human_body_metadata(self) -> dict[str, str]:
        from twin import body as bodymod
        from twin.cell.proximity import robot_capsules

        op = self.scenario.operator
        meta = bodymod.metadata(op.stature, op.handedness_index)
        meta["operator"] = json.dumps({"stance": list(op.stance), "facing_rad": op.facing, "stature_m": op.stature,
                                       "handedness": op.handedness, "reach": op.reach, "peak_speed": op.peak_speed,
                                       "approach_speed": op.approach_speed,
                                       "source": "track" if op.track is not None else "fmu"}, sort_keys=True)
        # The robot's capsules in its link frames (the /tf frames of the links; the screwdriver's is tool0's).
        meta["robot_capsules"] = json.dumps([
            {"name": c.link, "frame": "tool0" if c.body == "screwdriver" else c.body, "a": list(c.a), "b": list(c.b),
             "radius": c.radius} for c in robot_capsules()])
        return meta


    def work(self) -> dict[str, int]:
        """What the run cost in component steps: the event-driven master's saving over lock-step, counted
        (deterministic, unlike the wall clock): macro steps on the clock, run one by one and skipped in
        stretches, MuJoCo steps, FMU doStep calls and CAN exchanges."""
        return {"macro_steps": self.metrics.steps, "executed_steps": self._executed, "skipped_stretches": self._skips,
                "physics_steps": self.cell.steps, "fmu_steps": self.human.do_steps,
                "can_exchanges": self.link.exchanges}

    def _emit(self, t: float, record: ev.Record) -> None:
        if self.recorder is not None:
            self.recorder.event(t, record)

    def _estimate(self) -> float:
        from planner.evaluator import run_planner

        try:
            res = run_planner(self.product, "greedy-v1", seed=self.cfg.seed)
            return max(res.makespan_s * 1.3, 10.0)
        except Exception:  # noqa: BLE001 - only a progress-bar estimate
            return 120.0

    def _finish(self, wall0: float, interrupted: bool, reason: str) -> dict[str, Any]:
        if self._summary is not None:
            return self._summary
        wall = time.perf_counter() - wall0
        self.cpu_s = time.process_time() - (time.process_time() if self._cpu0 is None else self._cpu0)
        makespan = self.state.makespan or _clock(self.metrics.steps, self.h)
        summary = self.metrics.summary(
            makespan=makespan, protective_stops=self.monitor.stops,
            time_in_stop_s=self.monitor.time_in_stop_steps * self.h, wall_s=wall, interrupted=interrupted,
            finished=reason == "finished", reason=reason,
            extra={"run_id": self.run_id, "mode": self.product.cell.mode, "setup_s": round(self.setup_s, 6),
                   "can_stats": self.link.stats,
                   "blocked": sorted(rules.blocked_closure(self.product, self.state.cap.tasks, self.state.done)),
                   "deadlock": self.liveness.deadlock,
                   "work": self.work(),
                   **(self.planner.summary_extra() if hasattr(self.planner, "summary_extra") else {}),
                   **(self.supervisor.finish(self._port) if self.supervisor is not None else {})},
        )
        from twin.runfolder import is_disk_full

        if reason.startswith("incomplete"):
            summary["incomplete"] = True
        try:
            if self.recorder is not None:
                t_end = _clock(self.metrics.steps, self.h)
                try:
                    self._emit(t_end, ev.RunFinished(interrupted, makespan, reason))
                    # The whole KPI object, so an offline review needs nothing but the MCAP. Message payloads stay
                    # deterministic; what depends on the wall clock goes into a metadata record of its own.
                    self.recorder.kpi(t_end, {"final": True, **deterministic_view(summary)})
                    self.recorder.metadata("wall_clock", {k: summary[k] for k in WALL_CLOCK_KEYS})
                finally:
                    self.recorder.close()
        except OSError as exc:
            if not is_disk_full(exc):
                raise
            summary["incomplete"] = True
            if not reason.startswith("incomplete"):
                summary["end_reason"] = f"incomplete: disk full while closing the logs ({exc.strerror or exc})"
            self._disk_full = exc
        finally:
            if self.can_log is not None:
                try:
                    self.can_log.close()
                except OSError as exc:
                    if not is_disk_full(exc):
                        raise
                    summary["incomplete"] = True
            if not self.keep_open:  # a twin kept for another run (rearm) keeps its FMU and buses
                self.close()
            if self.out_dir is not None:
                self._write_summary(summary)
        self._summary = summary
        return summary



def _source(scenario: Scenario) -> dict[str, str]:
    """The scenario file's text, so a what-if can rebuild the run and check it against the hash."""
    try:
        return {"source": Path(scenario.path).read_text()}
    except (OSError, UnicodeDecodeError):
        return {}


def _content_hash(scenario: Scenario) -> str:
    """SHA-256 of the scenario file's bytes (of its canonical JSON when it came from no file)."""
    import hashlib

    try:
        data = Path(scenario.path).read_bytes()
    except OSError:
        data = json.dumps(scenario.raw, sort_keys=True).encode()
    return hashlib.sha256(data).hexdigest()


# Violations counted as unsafe assignments in the summary: a task given to a worker that may never do it.
UNSAFE_ASSIGNMENT_KINDS = frozenset({ViolationKind.HAZARDOUS_TO_HUMAN, ViolationKind.RUSTED_TO_ROBOT,
                                     ViolationKind.ABILITY, ViolationKind.OUT_OF_RANGE})


