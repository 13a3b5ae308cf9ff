"""A co-simulated run: MuJoCo cell, human FMU and CAN screwdriver on one clock.

:class:`Twin` builds the run's components (:mod:`twin.core.components`: ``human``, ``robot``, ``screwdriver``,
``safety``, ``round``, ``recording``, ``liveness``, and the task ledger), checks them against the diagram
(:mod:`twin.core.diagram`) and holds the run's Context (:mod:`twin.core.context`: what a snapshot of the run holds).
The loop that steps the components, one turn per macro step, is :class:`twin.core.master.Master`; the logs and
``summary.json`` are :class:`twin.core.runlog.RunLogs`. A run can be paused for its caller, snapshotted,
restored, forked into another twin and re-armed from one of its snapshots (a what-if, ``twin.apps.whatif``; the
next episode of a sweep); a supervisor acts on it only through its narrow port (``twin.core.components.port``).

The twin owns every seeded generator (human noise through the FMU's ``seed`` parameter, screwdriver
breakaway torques, part removal failures, the planner's seed), so the same scenario, planner and seed give
the same decisions, KPIs and log payloads.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from planner import rules
from planner.domain import Product
from planner.domain import TaskDone as PlannerTaskDone
from planner.domain import TaskFailed as PlannerTaskFailed
from planner.registry import make as make_planner
from twin.core import events as ev
from twin.core.components.clock import clock as _clock
from twin.core.components.human import HumanComponent
from twin.core.components.ledger import TaskLedger
from twin.core.components.liveness import Liveness
from twin.core.components.recording import RecordingComponent
from twin.core.components.robot import RobotComponent
from twin.core.components.round import PlannerRound
from twin.core.components.safety import SafetyComponent, SafetyMonitor, SSMConfig  # noqa: F401
from twin.core.components.screwdriver import EmulatorUnavailable, ScrewdriverLink, TwinError  # noqa: F401 - re-exported
from twin.core.components.state import EndReason, RunState
from twin.core.config import TwinConfig  # noqa: F401 - re-exported: the twin's configuration
from twin.core.context import Context, ForkError, Snapshot
from twin.core.master import PAUSED, VETO_HOLD_S, Forced, Master  # noqa: F401 - PAUSED, VETO_HOLD_S: re-exported
from twin.core.metrics import WALL_CLOCK_KEYS, RunMetrics, deterministic_view
from twin.core.runlog import RunLogs
from twin.core.scenario import Scenario


class Twin(Master, RunLogs):
    """One co-simulated run. ``run()`` returns the summary; files land in ``out_dir``."""

    LEDGER = TaskLedger  # what moves the task ledger (a subclass may watch it, e.g. twin.perf.rhc)

    def __init__(self, scenario: Scenario, config: TwinConfig, out_dir: Path | None = None,
                 run_id: str | None = None, *, components: dict[str, Any] | None = None,
                 sinks: list[Any] | None = None):
        """``components`` replaces built-in components by name (``human``, ``planner``, ``predictor``); an
        injected human must offer the FMU adapter's ports (see ``twin.core.diagram``). ``sinks`` are extra
        recorder sinks (objects), next to those ``config.sinks`` names."""
        from twin.core.scenario import with_cell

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
        # Where the run pauses for its caller (twin.apps.whatif), and the decisions it is told to take.
        self.pause_at_round: int | None = None
        self.pause_at_step: int | None = None
        self.forced: dict[int, Forced] = {}
        self.keep_round_snapshot = False  # a snapshot before every round (the supervisor's what-if)
        self.round_snapshot: Snapshot | None = None
        self._context: Context | None = None  # built at the first snapshot
        self.prefix: tuple = ()  # what a fork's sinks hear first (twin.core.recorder.memory.MemorySink.mark)
        self._branch: Twin | None = None  # the reused branch twin of this run's what-ifs (branch_twin)
        self.keep_open = False  # a finished run keeps its FMU and buses for rearm (sweeps, what-if)
        self._closed = False
        self._summary: dict[str, Any] | None = None
        self._disk_full: OSError | None = None
        self.can_log = None
        self._stop_signal: int | None = None  # a SIGINT/SIGTERM deferred to the next check (_interrupts_deferred)
        self._raise_now = False
        self._cpu0: float | None = None
        self.cpu_s = 0.0
        self.state = RunState.start(self.product, config.failure_cap)
        self.ledger = self.LEDGER(self.state, self.metrics, self.product, self.rng, self._emit)
        self.liveness = Liveness(self.product, self.robot.cell.proximity.radii, timeout_s=config.watchdog_s,
                                 planner_id=config.planner, h=self.h, emit=self._emit,
                                 facing=scenario.operator.facing)
        self.recording = RecordingComponent(None, config, extra_sinks=self._extra_sinks)
        try:
            self.diagram = self._wire()
        except BaseException:
            self._release()  # a misfit component leaves no open bus or FMU behind either
            raise
        if self._wants_twin:
            from twin.core.branch import BranchOffer

            self.planner.attach_twin(BranchOffer(self))
            self.keep_round_snapshot = True  # its rounds fork the run from the snapshot before them
        # Asked in this order for the first step each needs; the cheapest answers first.
        self._stepped = [self.diagram.systems[k] for k in ("screwdriver", "human", "robot", "liveness")]
        # What the master reads through the diagram: the round's decision (the wire round.decision ->
        # ledger.decision, the supervisor's gate between) and what it books in the metrics.
        d = self.diagram
        self._decide = d.input("ledger.decision")
        self._hand = d.output("human.hand")
        self._monitored_range = d.output("safety.monitored_range")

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
        port (twin.core.components.port.SupervisorPort), which is returned, never the twin."""
        from twin.core.components.port import SupervisorPort

        self.supervisor = supervisor
        self._port = SupervisorPort(self)
        return self._port

    # -- the run's state (twin.core.context) ------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """The whole run's state at the macro step the loop stands at (twin.core.context lists what it holds).

        Raises:
            ForkError: a part cannot be saved (a planner without ``snapshot``, a human without FMU state).
        """
        return self._ctx().snapshot(self.n, _clock(self.n, self.h), self.state.round)

    def _ctx(self) -> Context:
        if self._context is None:
            from twin.core.context import twin_context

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
        (twin.core.branch.branch_kpis): recording off, the planner's base where it looks ahead."""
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
            from twin.core.branch import BranchOffer

            p.attach_twin(BranchOffer(self))

    # -- wiring -------------------------------------------------------------------------
    def _wire(self):
        """The checked diagram of this run's components (``twin.core.diagram``); raises TwinError on a misfit."""
        from twin.core.diagram import WiringError, build_twin_diagram

        systems = {"human": self.human, "robot": self.robot, "screwdriver": self.link, "safety": self.safety,
                   "round": self.rounds, "ledger": self.ledger, "recorder": self.recording,
                   "liveness": self.liveness}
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
        from twin.core.cell.checks import check_reachability
        from twin.core.cell.kinematics import Kinematics
        from twin.core.cell.scene import Cell

        product = self.product
        cell = Cell(product)
        kin = Kinematics(product.cell.robot_base)
        problems = check_reachability(product, kin)
        if human is None:
            from twin.core.cell.checks import check_operator_reach

            problems += check_operator_reach(self.scenario)
        if problems:
            raise TwinError("; ".join(problems))
        self.human = HumanComponent(human if human is not None else self._make_human(), self.h, self.cfg.lockstep)
        from twin.core import body as bodymod

        cell.proximity.set_radii(bodymod.radii(self.scenario.operator.stature))
        self.robot = RobotComponent(cell, kin, seed=int(self.cfg.seed), h=self.h, lockstep=self.cfg.lockstep)
        self.link = ScrewdriverLink(self.cfg, int(self.cfg.seed))

    def _make_human(self):
        from twin.core import shadow
        from twin.core.components.human import HumanFMU, fmu_path

        c = self.product.cell
        if self.scenario.operator.track is not None:  # a recorded body track (twin.core.shadow), not the FMU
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
        from twin.core.runfolder import DiskFull, is_disk_full, signals_held, sigterm_as_interrupt

        interrupted = False
        reason: str = EndReason.FINISHED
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
                reason = EndReason.INTERRUPTED
            except BaseException as exc:
                interrupted = True
                full = is_disk_full(exc)
                reason = (f"{EndReason.INCOMPLETE}: disk full ({getattr(exc, 'strerror', None) or exc})" if full
                          else f"{EndReason.ERROR}: {type(exc).__name__}: {exc}")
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
            finished=reason == EndReason.FINISHED, reason=str(reason),
            extra={"run_id": self.run_id, "mode": self.product.cell.mode, "setup_s": round(self.setup_s, 6),
                   "can_stats": self.link.stats,
                   "blocked": sorted(rules.blocked_closure(self.product, self.state.cap.tasks, self.state.done)),
                   "deadlock": self.liveness.deadlock,
                   "work": self.work(),
                   **(self.planner.summary_extra() if hasattr(self.planner, "summary_extra") else {}),
                   **(self.supervisor.finish(self._port) if self.supervisor is not None else {})},
        )
        from twin.core.runfolder import is_disk_full

        if EndReason.of(reason) is EndReason.INCOMPLETE:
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
            if EndReason.of(reason) is not EndReason.INCOMPLETE:
                summary["end_reason"] = f"{EndReason.INCOMPLETE}: disk full while closing the logs ({exc.strerror or exc})"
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



