"""The co-simulation master: MuJoCo cell, human FMU and CAN screwdriver on one clock.

Time is an integer macro-step counter ``n`` with ``t = n * h`` (default
h = 10 ms). One macro step, in this order:

1. **Round** -- if a worker is free (both, in a sequential cell) and tasks
   remain, the twin builds a ``CellState`` from the components' outputs at
   ``t``, runs the predictor and the planner, and dispatches the decision:
   robot => IK => Ruckig => (tool action: the CAN screwdriver for screws, a
   removal model for parts); human => FMU inputs.
2. **Human** -- the FMU gets the robot tool position at ``t`` and does
   ``doStep(t, h)``. The tool position it sees is therefore one macro step old
   by the time the FMU reaches ``t + h`` -- the usual Jacobi coupling of a
   co-simulation. It is harmless here because the human model only uses it to
   choose a stand-by direction (000 Sec. III-A), on a scale of seconds.
3. **Robot** -- ``h / 2 ms`` MuJoCo substeps; each one a Ruckig ``update`` with
   the speed override the safety monitor set at the end of the previous step
   (one step old: the monitor's reaction time T_r covers it), then ``mj_step``.
4. **CAN** -- driver and emulator exchange the frames due at ``t + h``.
5. **Safety** -- hand (FMU at ``t + h``) vs tool (MuJoCo at ``t + h``): the
   monitor sets the override for the next step and reports stops and
   violations.
6. **Outcomes** -- the FMU's ``tasks_done`` counter and the robot executor's
   outcome end tasks; a failure returns the task to the pool and reaches the
   planner through ``observe``.
7. **Record** -- every ``frame_every`` steps a frame goes to the sinks.

**Event-driven.** The list above is one lock-step macro step (``TwinConfig.lockstep``, ``twin run
--lockstep``: the reference). By default each component is stepped only when it has something to do: a
resting hand is not stepped (one long ``doStep`` up to the FMU's ``next_event_s``), an arm holding its pose
has no substeps, CAN frames are exchanged when one is due, and stretches where nothing moves are skipped
in one go up to the next event (``_quiet_steps``, ``_skip``), never past it: decisions happen at the same
simulated times as in lock-step. docs/ARCHITECTURE.md draws the components and their rates.

The orchestrator owns every seeded generator (human noise through the FMU's
``seed`` parameter, screwdriver breakaway torques, part removal failures,
the planner's seed), so the same scenario, planner and seed give the same
decisions, KPIs and log payloads.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner import rules
from planner.base import excluded_tasks
from planner.domain import (
    Assignment,
    CellState,
    Failure,
    Product,
    Task,
    WorkerState,
)
from planner.domain import TaskBlocked as PlannerTaskBlocked
from planner.domain import TaskDone as PlannerTaskDone
from planner.domain import TaskFailed as PlannerTaskFailed
from planner.registry import make as make_planner
from planner.rules import Violation, ViolationKind
from twin import events as ev
from twin import watchdog as wd
from twin.config import TwinConfig  # noqa: F401 - re-exported: the twin's configuration
from twin.errors import UserError
from twin.metrics import WALL_CLOCK_KEYS, RunMetrics, deterministic_view
from twin.safety import SafetyMonitor, SSMConfig  # noqa: F401
from twin.scenario import Scenario

# Simulated seconds a vetoed pairing stays out of the rounds when nothing else changes (twin/live/session.py).
VETO_HOLD_S = 5.0


class TwinError(UserError):
    """A run cannot start (bad scenario for the cell, unreachable task, no emulator...)."""


class EmulatorUnavailable(TwinError):
    """``--external-emulator``: no emulator answers on the bus (the message names the bus and the fix)."""


@dataclass
class _Active:
    task: Task
    worker: str
    start_s: float
    round: int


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
        try:
            self._build_components(injected.get("human"))
        except BaseException:
            self._release()  # an interrupt or refusal while building leaves no open bus or FMU behind
            raise
        self.monitor = SafetyMonitor(config.ssm)
        # The safety ranges in force (a supervisor may change SR1/SR2 live); which one applies is the rule
        # book's (planner.rules.safety_range), not the FMU's own output, so twin and planners agree.
        self.sr_cell = self.product.cell
        self._sr_now = self.sr_cell.sr1
        self.metrics = RunMetrics(scenario.name, config.planner, config.predictor, config.seed, self.h)
        self.recorder = None
        # Human-on-the-loop (twin.live.Supervision): paces and pauses the loop, gates every decision.
        self.supervisor = None
        self.setup_s = 0.0
        self._estimate_s = 120.0
        self.diagram = self._wire()

    # -- wiring -------------------------------------------------------------------------
    def _wire(self):
        """The checked diagram of this run's components (``twin.diagram``); raises TwinError on a misfit."""
        from twin.diagram import WiringError, build_twin_diagram
        from twin.recorder import Recorder

        systems = {"human": self.human, "robot": self.cell, "executor": self.executor, "screwdriver": self.driver,
                   "safety": self.monitor, "round": self.planner,
                   "recorder": Recorder(self._extra_sinks)}
        try:
            return build_twin_diagram(systems)
        except WiringError as exc:
            raise TwinError(f"wiring: {exc}") from exc

    def _release(self) -> None:
        for name in ("bus", "emu_bus"):
            bus = getattr(self, name, None)
            if bus is not None:
                try:
                    bus.shutdown()
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass
        human = getattr(self, "human", None)
        if human is not None and hasattr(human, "terminate"):
            human.terminate()

    def _build_components(self, human=None) -> None:
        from twin.cell.checks import check_reachability
        from twin.cell.kinematics import Kinematics
        from twin.cell.scene import Cell

        product = self.product
        self.cell = Cell(product)
        self.kin = Kinematics(product.cell.robot_base)
        problems = check_reachability(product, self.kin)
        if problems:
            raise TwinError("; ".join(problems))
        self.human = human if human is not None else self._make_human()
        self._build_robot()
        from twin.predictor_data import standby_hint  # the same formula that labels the CNN's training data

        self._standby_hint = standby_hint  # imported at setup (it pulls in the image renderer)

    def _make_human(self):
        from twin.human_fmu import HumanFMU, fmu_path

        c = self.product.cell
        return HumanFMU(fmu_path(), instance_name="human", parameters={
            "hand_speed": c.hand_speed, "x0": c.human_start[0], "y0": c.human_start[1], "z0": c.human_start[2],
            "sr1": c.sr1, "sr2": c.sr2, "comfort_distance": c.comfort_distance, "seed": int(self.cfg.seed),
        })

    def _build_robot(self) -> None:
        from twin.cell.task_executor import RobotTaskExecutor

        self.executor = RobotTaskExecutor(self.cell, self.kin, seed=int(self.cfg.seed))
        self.follower = self.executor.motion
        self._build_screwdriver()

    def _build_screwdriver(self) -> None:
        from drivers.screwdriver.bus import open_bus
        from drivers.screwdriver.driver import ScrewdriverDriver

        if self.cfg.external_emulator and self.cfg.bus == "virtual":
            raise EmulatorUnavailable("--external-emulator: the virtual bus lives inside this process, so no other process "
                            "can reach it; use --bus udp_multicast or --bus socketcan")
        channel = self.cfg.channel()
        self.bus = open_bus(self.cfg.bus, channel)
        self.emulator = None
        self.emu_bus = None
        if not self.cfg.external_emulator:
            from drivers.screwdriver.emulator import ScrewdriverEmulator

            self.emu_bus = open_bus(self.cfg.bus, channel)
            # Idle status every 100 ms (10 ms while loosening): the same information, a tenth of the frames.
            self.emulator = ScrewdriverEmulator(self.emu_bus, seed=int(self.cfg.seed), idle_status_period_s=0.1)
        self.driver = ScrewdriverDriver(self.bus)
        if self.cfg.external_emulator:
            self._await_emulator()

    def _await_emulator(self) -> None:
        """An external emulator must be alive before the first step: wait for its heartbeat, or refuse."""
        if self.driver.wait_for_heartbeat(self.cfg.emulator_timeout_s) is None:
            raise EmulatorUnavailable(
                f"--external-emulator: no heartbeat from the screwdriver emulator on {self.cfg.bus} "
                f"{self.cfg.bus_channel} within {self.cfg.emulator_timeout_s:g} s (--emulator-timeout); start it "
                f"with `python -m drivers.screwdriver.emulator --bus {self.cfg.bus} --channel {self.cfg.bus_channel}`")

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
    def run(self, progress: Callable[[float, float], None] | None = None) -> dict[str, Any]:
        """Run to the end (or ``max_sim_time``); always closes the logs and writes ``summary.json``.

        ``progress(t, estimate)`` is called about once per simulated second.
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
                    reason = self._loop(progress)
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
        if getattr(self, "_disk_full", None) is not None:
            raise DiskFull(f"disk full while closing the logs ({self._disk_full.strerror or self._disk_full}); what "
                           "was written stays readable, the summary is marked incomplete")
        return summary

    @contextlib.contextmanager
    def _interrupts_deferred(self):
        """SIGINT/SIGTERM while the logs open and during the loop take effect at the next check
        (:meth:`check_interrupt`: after the logs are open, every macro step), never inside a write: a
        KeyboardInterrupt raised in the middle of the MCAP header or of a record would cut it in half."""
        self._stop_signal: int | None = None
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
        if getattr(self, "_stop_signal", None) is not None:
            raise KeyboardInterrupt

    def _loop(self, progress) -> str:
        h = self.h
        product = self.product
        self.remaining: list[str] = list(product.ids)
        self.done: set[str] = set()
        self.failures: list[Failure] = []
        self.fail_count: dict[str, int] = {}
        self.active: dict[str, _Active | None] = {"human": None, "robot": None}
        self.task_state = {tid: "pending" for tid in product.ids}
        self.round = 0
        self.last_human_task: str | None = None
        self.pending_standby: dict[str, Any] | None = None
        self.override = 1.0
        self.makespan = 0.0
        self._tasks_done_seen = 0
        self._need_round = True
        self._aside_for: tuple[str, int] | None = None
        self._aside_attempt = 0
        self.cap = rules.FailureCap(product, self.cfg.failure_cap)
        self.watchdog = wd.ProgressWatchdog(self.cfg.watchdog_s)
        self.ladder = wd.StallLadder()
        self._task_event = False
        self._stop_reason: str | None = None
        self._stall_excluded: set[tuple[str, str]] = set()
        # Pairings the supervisor vetoed: out of the rounds until a task starts or ends, or VETO_HOLD_S passed,
        # so the same question is not asked again at every macro step; counted for the deadlock's blame.
        self._vetoed: dict[tuple[str, str], float] = {}
        self._vetoes_since_event: dict[tuple[str, str], int] = {}
        self._last_refused: list[Violation] = []
        self._last_stop_distance = 0.0
        self._robot_result = None
        lockstep = self.cfg.lockstep
        max_steps = int(round(self.cfg.max_sim_time / h))
        self._emit(0.0, ev.RunStarted(self.run_id, self.scenario.name, self.cfg.planner, self.cfg.predictor,
                                      self.cfg.seed, h, product.cell.mode))
        hout = self.human.outputs()
        self._hout = hout
        self.hand = (hout.hand_x, hout.hand_y, hout.hand_z)
        self._fmu_t = 0.0  # where the FMU's clock stands (behind t while the hand rests unstepped)
        self._inputs_seen = -1  # FMU inputs changed since its last step: it must be stepped
        self._tx_seen = self.driver.tx_count if hasattr(self.driver, "tx_count") else -1
        self._status = None  # the safety monitor's last answer
        self._frame_dirty = True  # something the frames show changed since the last frame
        self._human_logged = None  # the FMU outputs last written to /human
        estimate = self._estimate_s
        next_progress = 0
        n = 0
        realtime = self.cfg.external_emulator if self.cfg.realtime is None else self.cfg.realtime
        wall0 = time.perf_counter()
        while True:
            self.check_interrupt()
            t = _clock(n, h)
            if realtime:
                # Another process answers on the wall clock: never run ahead of it.
                ahead = t - (time.perf_counter() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
            if not any(self.active.values()) and rules.nothing_left(
                    product, self.remaining, self.done, excluded=excluded_tasks(self.planner) if self.remaining else (),
                    blocked_tasks=self.cap.tasks):
                self.makespan = t
                return "blocked" if self.cap.tasks else "finished"
            if n >= max_steps:
                return f"max_sim_time {self.cfg.max_sim_time} s reached"
            held = self.supervisor is not None and self.supervisor.tick(self, t)
            if self._vetoed and t >= min(self._vetoed.values()) + VETO_HOLD_S - 1e-9:
                self._vetoed.clear()  # ask again: the hand may have moved on
                self._need_round = True
            if held:
                self.override = 0.0  # paused by the supervisor: the robot holds, no round starts
            if self._need_round and self._free_workers() and self.remaining and not held:
                self._human_sync(n)  # the FMU reaches t with its old inputs before a decision changes them
                self._round(t)
            k = 0 if lockstep else self._quiet_steps(n, max_steps)
            if k:
                self._skip(n, k)
                n += k
            else:
                self._step(n)
                n += 1
            if self._stop_reason is not None:
                return self._stop_reason
            if progress is not None and n >= next_progress:
                progress(n * h, estimate)
                next_progress = n + int(round(1.0 / h))

    # -- event-driven stepping ---------------------------------------------------------
    def _event_step(self, t_event: float, n: int) -> int:
        """The first macro step (from ``n`` on) whose end reaches ``t_event``: a lower bound by 1e-6 of a
        step, so rounding can only make the master look one step early, never step past the event."""
        if not math.isfinite(t_event) or t_event > 1e29:
            return 1 << 62
        return max(n, int(math.ceil(t_event / self.h - 1e-6)) - 1)

    def _human_quiet(self) -> bool:
        """The hand rests (working or standing by) and no input changed since the FMU's last step."""
        hout = self._hout
        return (hout.hand_speed_now == 0.0 and hout.state in (0, 2)
                and self.human.input_version == self._inputs_seen)

    def _quiet_steps(self, n: int, max_steps: int) -> int:
        """How many macro steps from ``n`` on change nothing but clocks: the hand rests, the arm holds its
        pose, no task ends and no decision is due. The master skips them in one go and lands on the step
        of the earliest event, so decisions happen at the same simulated times as in lock-step."""
        if (self.emulator is None or self.supervisor is not None or self._robot_result is not None or self._task_event
                or self._stop_reason is not None or self.driver.busy or not self._human_quiet()):
            return 0
        if self._needs_aside():
            return 0
        until = self.executor.quiescent_until(self.override)
        if until is None:
            return 0
        # The watchdog's deadline is an event too: the step where a stall would be seen is a normal one.
        stall = self._event_step(self.watchdog.since + self.watchdog.timeout_s - 1e-6, n) - 1
        end = min(self._event_step(until, n), self._event_step(self._hout.next_event_s, n), stall, max_steps)
        return max(0, end - n)

    def _skip(self, n: int, k: int) -> None:
        """Macro steps ``n .. n + k - 1`` in one go: the monitor and the KPIs see k steps of an unchanged
        cell, the CAN link exchanges the frames due meanwhile, the recorder writes one frame if the last
        change is not on record yet."""
        h = self.h
        t1 = _clock(n + 1, h)
        hout = self._hout
        tcp = self.cell.tcp_position()
        v_r = float(self.follower.tcp_speed()) if self.executor.status.busy else 0.0
        sep = float(math.dist(self.hand, tuple(tcp)))
        status = self._safety(t1, sep, hout, v_r)
        if k > 1 and status.stopped:
            self.monitor.time_in_stop_steps += k - 1
        idle = {w: self.active[w] is None and bool(self.remaining) for w in ("human", "robot")}
        self.metrics.step_many(k, sep, self._sr_now, idle)
        # Liveness: nothing moves and no task starts or ends in these steps; the watchdog sees the first
        # (it may re-anchor there, as in lock-step) and its deadline lies beyond the last (_quiet_steps).
        self.watchdog.step(t1, self.hand, tuple(float(x) for x in tcp), False)
        frames = self._can_due_between(n, n + k)
        if self.recorder is not None:
            for f in frames:
                self.recorder.can(f)
            fe = self.cfg.frame_every
            first = ((n + 1 + fe - 1) // fe) * fe  # first frame step in (n, n + k]
            if self._frame_dirty and first <= n + k:
                self._record_frame(_clock(first, h), hout, tcp, v_r, status)
                self._frame_dirty = False
            he = self.cfg.human_every
            first = ((n + 1 + he - 1) // he) * he
            if first <= n + k and hout != self._human_logged:
                self.recorder.human(_clock(first, h), self.human.outputs_dict(hout))
                self._human_logged = hout

    def _can_due_between(self, n: int, n_end: int) -> list[ev.CanFrame]:
        """Exchange CAN frames at the ends of steps ``n .. n_end - 1`` where the device has a frame due
        (its idle status and heartbeat), as lock-step would at every step end."""
        from drivers.screwdriver.emulator import TICK_S

        em = self.emulator
        h = self.h
        frames: list[ev.CanFrame] = []
        for _ in range(10000):
            d = em.next_due_tick()
            m = max(n + 1, int(math.ceil(d * TICK_S / h - 1e-6)))
            while int(_clock(m, h) / TICK_S + 1e-6) < d:
                m += 1
            if m > n_end:
                break
            frames += self._can_exchange(_clock(m, h))
        return frames

    def _human_sync(self, n: int) -> None:
        """Bring the FMU to ``t_n`` with the inputs it has (one long step over a resting hand)."""
        t = _clock(n, self.h)
        if self._fmu_t < t:
            tcp0 = self.cell.tcp_position()
            self.human.set_inputs(robot_x=float(tcp0[0]), robot_y=float(tcp0[1]), robot_z=float(tcp0[2]))
            self.human.do_step(self._fmu_t, t - self._fmu_t)
            self._fmu_t = t

    def _human_step(self, n: int):
        """The FMU over step ``n``, seeing the tool where it is at ``t``; a resting hand whose phase does
        not end in this step is not stepped (the FMU is exact whatever the step size, fmus/README.md)."""
        if (not self.cfg.lockstep and self._human_quiet()
                and n < self._event_step(self._hout.next_event_s, n)):
            return self._hout
        self._human_sync(n)
        h = self.h
        t = _clock(n, h)
        tcp0 = self.cell.tcp_position()
        self.human.set_inputs(robot_x=float(tcp0[0]), robot_y=float(tcp0[1]), robot_z=float(tcp0[2]))
        self.human.do_step(t, h)
        self._fmu_t = _clock(n + 1, h)
        self._inputs_seen = self.human.input_version
        self._hout = self.human.outputs()
        return self._hout

    def _can_due(self, t: float) -> bool:
        """Lock-step exchanges every step; otherwise only when the driver has a job or sent a frame, or the
        device has a frame due at ``t`` (an emulator in another process is always polled)."""
        if self.cfg.lockstep or self.emulator is None:
            return True
        from drivers.screwdriver.emulator import TICK_S

        return (self.driver.exchange_due(self._tx_seen)
                or self.emulator.next_due_tick() <= int(t / TICK_S + 1e-6))

    def _free_workers(self) -> list[str]:
        free = [w for w in ("human", "robot") if self.active[w] is None]
        if self.product.cell.mode == "sequential" and len(free) < 2:
            return []
        return free

    # -- rounds ------------------------------------------------------------------------
    def _state(self, t: float) -> CellState:
        tcp = tuple(float(x) for x in self.cell.tcp_position())
        workers = {}
        for w, pos in (("human", self.hand), ("robot", tcp)):
            a = self.active[w]
            workers[w] = WorkerState(busy=a is not None, position=tuple(pos), task=a.task.id if a else None)
        return CellState(
            t=t, done=frozenset(self.done), remaining=tuple(self.remaining), workers=workers,
            failures=tuple(self.failures), round=self.round, last_human_task=self.last_human_task,
            in_progress=tuple(a.task.id for a in self.active.values() if a is not None),
            blocked=frozenset(self.cap.pairs | self._stall_excluded | set(self._vetoed)),
        )

    def _round(self, t: float) -> None:
        self.round += 1
        state = self._state(t)
        free = state.free_workers()
        self._emit(t, ev.RoundStarted(self.round, list(state.remaining), sorted(self.done), free,
                                      list(state.workers["human"].position), list(state.workers["robot"].position),
                                      [f.task for f in self.failures]))
        wall = time.perf_counter()
        decision = self.planner.decide(state)
        latency_ms = (time.perf_counter() - wall) * 1e3
        assignments, refused = rules.admit(self.product, state, decision.assignments, blocked=state.blocked)
        for v in refused + rules.separation_at_start(self.product, state, assignments):
            self._violation(v)
        self._last_refused = refused
        predicted = None
        predicted_dir = None
        human_task = next((a.task for a in assignments if a.worker == "human"), None)
        if human_task is not None and self.predictor is not None:
            pred = self.predictor.predict(state, human_task, self.product)
            predicted = [float(x) for x in pred.position]
            predicted_dir = pred.direction
        elif human_task is not None:
            predicted = list(self.product.task(human_task).position)  # 'none': the hand stays at the task
        if predicted is None and decision.predicted_human is not None:
            predicted = [float(x) for x in decision.predicted_human]
        rec = ev.DecisionMade(
            round=self.round, planner=self.cfg.planner,
            decision=[{"task": a.task, "worker": a.worker} for a in assignments],
            preview=[{"task": a.task, "worker": a.worker} for a in decision.preview],
            cost=decision.cost, predicted_human=predicted, predictor=self.cfg.predictor,
            predicted_direction=predicted_dir, scores={k: float(v) for k, v in dict(decision.scores).items()},
            note=decision.note,
        )
        self.metrics.rounds.append({
            "round": self.round, "t_s": round(t, 6), "decision": rec.decision, "preview": rec.preview,
            "cost": decision.cost, "latency_ms": latency_ms, "predicted_human": predicted,
        })
        self._emit(t, rec)
        assignments, vetoed = self._supervisor_gate(assignments, state, t)
        for a in vetoed:
            pair = (a.task, a.worker)
            self._vetoed[pair] = t
            self._vetoes_since_event[pair] = self._vetoes_since_event.get(pair, 0) + 1
        for a in assignments:
            self._dispatch(a, t, predicted if a.worker == "human" else None, predicted_dir)
        # Until something changes (a task ends, a veto) there is nothing new to decide.
        self._need_round = bool(vetoed)

    def _supervisor_gate(self, assignments: list[Assignment], state: CellState,
                         t: float) -> tuple[list[Assignment], list[Assignment]]:
        """Pending decision -> supervisor -> (approved or reassigned, vetoed). A vetoed task stays in the pool
        and the planner hears the veto through ``observe``, as a failure of that worker."""
        if self.supervisor is None or not assignments:
            return assignments, []
        go, vetoed = self.supervisor.gate(self, assignments, state, t)
        for a in vetoed:
            self.failures.append(Failure(a.task, a.worker, "vetoed by the supervisor", t))  # type: ignore[arg-type]
            self.planner.observe(PlannerTaskFailed(a.task, a.worker, t, "vetoed by the supervisor"))  # type: ignore[arg-type]
        return go, vetoed

    def _violation(self, v: Violation, separation: float | None = None) -> None:
        """One typed violation into the summary and the event stream (planner.rules.Violation)."""
        self.metrics.violations.append(v.to_json())
        if v.kind in UNSAFE_ASSIGNMENT_KINDS:
            self.metrics.unsafe_assignments += 1
        self._emit(v.t, ev.SafetyViolation(v.kind.value, v.detail, separation, v.task, v.worker))

    def _dispatch(self, a: Assignment, t: float, predicted, predicted_dir) -> None:
        task = self.product.task(a.task)
        self.remaining.remove(task.id)
        self.active[a.worker] = _Active(task, a.worker, t, self.round)
        self._task_event = True
        self.task_state[task.id] = "active"
        self._emit(t, ev.TaskStarted(task.id, a.worker, self.round))
        if a.worker == "human":
            hint = self._hint(task)
            self.human.set_inputs(target_x=task.position[0], target_y=task.position[1], target_z=task.position[2],
                                  work_time=task.human_time, condition=1 if task.rusted else 0,
                                  hint_x=hint[0], hint_y=hint[1], command=1)
            self.pending_standby = {"task": task.id, "round": self.round, "predicted": predicted,
                                    "predicted_direction": predicted_dir}
        else:
            self._robot_start(task, t)

    def _hint(self, task: Task) -> tuple[float, float]:
        """000 Sec. III-A Case II: unit vector from the task toward the mean of the unfinished tasks."""
        others = [self.product.task(tid).position[:2] for tid in self.remaining if tid != task.id]
        return self._standby_hint(np.asarray(task.position[:2]), np.asarray(others).reshape(-1, 2))

    # -- one macro step -----------------------------------------------------------------
    def _step(self, n: int) -> None:
        h = self.h
        t1 = _clock(n + 1, h)
        # 2. human, seeing the tool where it is at t (one step old at t + h).
        hout = self._human_step(n)
        hand = (hout.hand_x, hout.hand_y, hout.hand_z)
        moved = math.dist(hand, self.hand)
        self.hand = hand
        self.cell.set_hand(np.asarray(hand), self.safety_range())
        # 3.-4. robot substeps with last step's override, then the CAN exchange at t + h.
        robot_outcome = self._robot_advance(n, self.override)
        new_frames = self._can_exchange(t1) if self._can_due(t1) else []
        tcp = self.cell.tcp_position()
        v_r = float(self.follower.tcp_speed()) if self.executor.status.busy else 0.0
        # 5. safety
        sep = float(math.dist(hand, tuple(tcp)))
        status = self._safety(t1, sep, hout, v_r)
        idle = {w: self.active[w] is None and bool(self.remaining) for w in ("human", "robot")}
        self.metrics.step(sep, self._sr_now, idle, moved)
        self._clear_the_way(hout)
        # 6. outcomes
        if hout.tasks_done > self._tasks_done_seen:
            self._tasks_done_seen = hout.tasks_done
            # Drop the command so the next task is a rising edge even at the same target.
            self.human.set_inputs(command=0)
            self._end_task("human", t1, "done", {})
            # The operator picks the stand-by point the moment the work ends (FMU standby_*); it is
            # what the predictor forecast (000 Sec. III), even if the next order cuts the drift short.
            if self.pending_standby is not None:
                self._standby_reached(t1, hout)
        if robot_outcome is not None:
            outcome, detail = robot_outcome
            self._end_task("robot", t1, outcome, detail)
        # 7. record
        self._frame_dirty = True
        if self.recorder is not None:
            for f in new_frames:
                self.recorder.can(f)
            if (n + 1) % self.cfg.frame_every == 0:
                self._record_frame(t1, hout, tcp, v_r, status)
                self._frame_dirty = False
            if (n + 1) % self.cfg.human_every == 0 and (self.cfg.lockstep or hout != self._human_logged):
                self.recorder.human(t1, self.human.outputs_dict(hout))
                self._human_logged = hout
        # 8. liveness (twin.watchdog)
        if self.watchdog.step(t1, hand, tuple(float(x) for x in tcp), self._task_event):
            self._on_stall(t1, sep, status)
        elif self._task_event:
            self.ladder.clear()
            self._stall_excluded.clear()
            self._vetoed.clear()
            self._vetoes_since_event.clear()
        self._task_event = False

    def safety_range(self) -> float:
        """The human's safety range in force now: 001 Eq. 1 as the rule book states it (SR2 while the
        human works on or heads to a rusted screw), with the ranges a supervisor may have changed."""
        a = self.active["human"]
        return rules.safety_range(self.sr_cell, a.task if a is not None else None)

    def _safety(self, t1: float, sep: float, hout, v_r: float):
        self._sr_now = sr = self.safety_range()
        status = self.monitor.check(sep, hout.hand_speed_now, v_r, sr,
                                    robot_active=self.active["robot"] is not None)
        self.override = status.override
        self._status = status
        if status.stop_started or status.stop_ended:
            self._emit(t1, ev.ProtectiveStop(status.stopped, sep, status.stop_distance))
        self._last_stop_distance = status.stop_distance
        for v in status.violations:
            robot_task = self.active["robot"].task.id if self.active["robot"] is not None else None
            self._violation(Violation(ViolationKind.SSM, t1, robot_task, "robot", v), sep)
        return status

    def _record_frame(self, t1: float, hout, tcp, v_r: float, status) -> None:
        self.recorder.frame(self._frame(t1, hout, tcp, v_r, status))
        self.recorder.kpi(t1, {"separation_m": status.separation, "protective_distance_m": status.protective_distance,
                               "stop_distance_m": status.stop_distance,
                               "safety_range_m": self._sr_now, "speed_override": status.override,
                               "tcp_speed": v_r, "hand_speed": hout.hand_speed_now,
                               "stopped": status.stopped})

    def _needs_aside(self) -> bool:
        """An idle operator stands in the robot's way (see ``_clear_the_way``): a step-aside is due."""
        return self._aside_target() is not None

    def _aside_target(self, attempt: int | None = None):
        """``(aside, k, clear, tool)`` for a step-aside the operator should make now, else None (no side effect)."""
        a = self.active["robot"]
        if a is None or self.active["human"] is not None:
            return None
        if attempt is None and self._aside_for is not None and self._aside_for[0] == a.task.id:
            return None
        p = a.task.position
        tool = tuple(float(x) for x in self.cell.tcp_position())
        c = self.monitor.config
        clear = max(self.product.cell.sr2 + c.uncertainty, self._last_stop_distance) + c.resume_margin + c.slow_band / 2
        if attempt is None and wd.distance_to_segment(self.hand, tool, p) >= clear:
            return None
        k = self._aside_attempt if attempt is None else attempt
        aside = wd.aside_point(self.hand, tool, p, clear * 1.05, k, fallback=self.product.cell.human_start)
        if aside is None:
            return None
        return aside, k, clear, tool

    def _clear_the_way(self, hout, *, attempt: int | None = None) -> bool:
        """An idle operator standing in the robot's way steps aside (FMU command 3).

        The SSM monitor would otherwise hold the robot for as long as the operator
        rests there -- forever, on a product as small as the HDD where every
        stand-by point lies within the safety range of some task. The way is the
        whole path from the tool's *actual* position to its task point; the
        operator goes to a point clear of it by the stop distance in force plus
        the monitor's margins (twin.watchdog.aside_point). ``attempt`` (from the
        watchdog, after a stall) asks for another direction. True when sent.
        """
        target = self._aside_target(attempt)
        if target is None:
            return False
        aside, k, clear, tool = target
        a = self.active["robot"]
        self._human_sync(self.metrics.steps)  # the FMU reaches t + h with its old inputs first
        self.human.set_inputs(target_x=aside[0], target_y=aside[1], target_z=aside[2], command=3)
        self._aside_for = (a.task.id, k)
        self._emit(_clock(self.metrics.steps, self.h), ev.Message(
            f"operator steps aside to ({aside[0]:.3f}, {aside[1]:.3f}) to clear task {a.task.id} for the robot "
            f"(tool at ({tool[0]:.3f}, {tool[1]:.3f}), clearance {clear:.3f} m)"))
        return True

    def _on_stall(self, t: float, sep: float, status) -> None:
        """The watchdog saw no progress: step aside, then re-plan without the stalled pairing, then end."""
        robot, human = self.active["robot"], self.active["human"]
        can_aside = robot is not None and human is None
        free = self._free_workers()
        can_replan = bool(free) and bool(self.remaining)
        action = self.ladder.next_action(can_aside, can_replan)
        self.watchdog.reset(t, self.hand, tuple(float(x) for x in self.cell.tcp_position()))
        if action == "aside":
            self._aside_attempt += 1
            if self._clear_the_way(self.human.outputs(), attempt=self._aside_attempt):
                return
            action = self.ladder.next_action(False, can_replan)
        if action == "replan":
            excluded = {(v.task, v.worker) for v in self._last_refused if v.task and v.worker}
            self._stall_excluded |= excluded
            self._need_round = True
            without = " without " + ", ".join(f"{a}->{b}" for a, b in sorted(excluded)) if excluded else ""
            self._emit(t, ev.Message(f"no progress for {self.watchdog.timeout_s:.0f} s: re-plan{without}"))
            return
        blocker, blocked, why = self._who_blocks(sep, status)
        self._emit(t, ev.Deadlock(blocker, blocked, why, round(t - self.watchdog.timeout_s, 6)))
        self.deadlock = {"blocker": blocker, "blocked": blocked, "reason": why}
        self._stop_reason = "deadlock"

    def _who_blocks(self, sep: float, status) -> tuple[str, str, str]:
        robot, human = self.active["robot"], self.active["human"]
        if robot is not None and status.stopped:
            who = "human" if human is None else f"human (on {human.task.id})"
            return who, f"robot (on {robot.task.id})", (
                f"protective stop: the hand is {sep:.3f} m from the tool, stop distance {status.stop_distance:.3f} m")
        left = sorted(set(self.remaining) - set(rules.blocked_closure(self.product, self.cap.tasks, self.done)))
        if self._vetoes_since_event:
            vetoes = ", ".join(f"{tk}->{w} {k} time{'s' if k > 1 else ''}"
                               for (tk, w), k in sorted(self._vetoes_since_event.items()))
            return "supervisor", ", ".join(self._free_workers()) or "cell", (
                f"every pairing left for tasks {', '.join(left)} was vetoed since the last task ended ({vetoes})")
        refused = "; ".join(f"{v.task}->{v.worker}: {v.kind.value}" for v in self._last_refused)
        return "planner " + self.cfg.planner, ", ".join(self._free_workers()) or "cell", (
            f"no admissible assignment for tasks {', '.join(left)}" + (f" (refused: {refused})" if refused else ""))

    def _end_task(self, worker: str, t: float, outcome: str, detail: dict[str, Any]) -> None:
        a = self.active[worker]
        if a is None:
            return
        self.active[worker] = None
        self._need_round = True
        self._task_event = True
        tid = a.task.id
        entry = {"task": tid, "worker": worker, "start_s": round(a.start_s, 6), "end_s": round(t, 6),
                 "outcome": "done" if outcome == "done" else "failed"}
        if outcome != "done":
            entry["reason"] = str(detail.get("reason", outcome))
        self.metrics.assignments.append(entry)
        if outcome == "done":
            self.done.add(tid)
            self.task_state[tid] = "done"
            self.cell.remove_task(tid)  # the screw or part visibly leaves the fixture
            if worker == "human":
                self.last_human_task = tid
            self._emit(t, ev.TaskFinished(tid, worker, a.start_s, detail))
            self.planner.observe(PlannerTaskDone(tid, worker, t))  # type: ignore[arg-type]
        else:
            self.task_state[tid] = "failed"
            self.fail_count[tid] = self.fail_count.get(tid, 0) + 1
            self.failures.append(Failure(tid, worker, str(detail.get("reason", outcome)), t))  # type: ignore[arg-type]
            reason = str(detail.get("reason", outcome))
            self._emit(t, ev.TaskFailedRecord(tid, worker, a.start_s, reason, detail))
            self.planner.observe(PlannerTaskFailed(tid, worker, t, reason))  # type: ignore[arg-type]
            pair_blocked, task_blocked = self.cap.failed(tid, worker)
            if task_blocked:
                self.task_state[tid] = "blocked"
            else:
                self.remaining.append(tid)
            if pair_blocked:
                who = None if task_blocked else worker
                self._emit(t, ev.TaskBlockedRecord(tid, who, self.cap.cap, reason))
                self.planner.observe(PlannerTaskBlocked(tid, who, t, self.cap.cap, reason))  # type: ignore[arg-type]

    def _standby_reached(self, t: float, hout) -> None:
        p = self.pending_standby
        self.pending_standby = None
        actual = [hout.standby_x, hout.standby_y, hout.standby_z]
        err = math.dist(actual, p["predicted"]) if p["predicted"] is not None else None
        self.metrics.prediction_error.append({"round": p["round"], "task": p["task"],
                                              "error_m": None if err is None else round(err, 6)})
        self._emit(t, ev.StandbyObserved(p["task"], p["round"], [float(x) for x in actual], p["predicted"],
                                         err, getattr(hout, "standby_direction", None), p["predicted_direction"]))

    # -- robot ------------------------------------------------------------------------------
    def _robot_start(self, task: Task, t: float) -> None:
        from twin.tool_actions import PartRemoval, ScrewdriverAction

        if task.kind == "screw":
            action = ScrewdriverAction(self.driver, self.emulator, task, self.rng)
        else:
            action = PartRemoval(task, self.rng)
        status = self.executor.start(task, action)
        if not status.busy:  # unreachable: reported at once, nothing moved
            self._robot_result = status.outcome

    def _robot_advance(self, n: int, override: float):
        """MuJoCo substeps of one macro step; returns (outcome, detail) when the robot task ended.

        Lock-step runs the physics every step. Otherwise an arm that holds its pose (no task, or a timed
        tool action under a steady override) is quiescent: its physics state stays exactly as it is, no
        substeps, until the step in which the tool action ends."""
        result = self._robot_result
        self._robot_result = None
        sub = int(round(self.h / self.cell.timestep))
        was_busy = self.executor.status.busy
        if not self.cfg.lockstep and result is None:
            until = self.executor.quiescent_until(override)
            if until is not None and n < self._event_step(until, n):
                return None
        if not was_busy:
            # The arm holds its last reference: nothing for the controller to do, physics only.
            self.cell.step(sub)
            sub = 0
        elif result is None and self.executor.play(sub, override):
            sub = 0  # the whole macro step only played the current move: no phase ended in it
        for k in range(sub):
            tk = _clock(n * sub + k + 1, self.cell.timestep)
            status = self.executor.step(tk, override)
            self.cell.step(1)
            if was_busy and not status.busy and result is None:
                result = status.outcome
                was_busy = False
        if result is None or self.active["robot"] is None:
            return None
        detail = dict(result.detail)
        if result.reason:
            detail["reason"] = result.reason
        return result.status, detail

    def _can_exchange(self, t: float) -> list[ev.CanFrame]:
        if self.emulator is not None:
            self.emulator.step(t)
        self.driver.step(t)
        self._tx_seen = getattr(self.driver, "tx_count", -1)
        frames = self.driver.drain_log()
        self.metrics.can_frames += len(frames)
        if self.recorder is None:  # decoded only for the log
            return []
        return [ev.CanFrame(f.t, f.arbitration_id, f.data, f.direction, f.name, f.signals) for f in frames]

    # -- recording ---------------------------------------------------------------------------
    def _open_logs(self) -> None:
        from twin.recorder import Recorder

        if self.out_dir:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._reserve_summary()
        if not (self.out_dir and self.cfg.logging):
            if self._extra_sinks:  # injected sinks hear the run even without files of our own
                self.recorder = Recorder(list(self._extra_sinks))
                self.recorder.start(self.metadata())
            return
        from twin.cell.description import URDF
        from twin.recorder import SinkContext, make_sink

        ctx = SinkContext(self.run_id, {t.id: t.position for t in self.product.tasks}, URDF,
                          serve=getattr(self.supervisor, "rerun_serve", None), scenery=self.cell.static_boxes(),
                          robot_base=self.product.cell.robot_base)
        # Each sink joins the recorder as soon as it exists, so whatever was opened gets closed.
        self.recorder = Recorder(list(self._extra_sinks))
        for name in self.cfg.sink_names():
            self.recorder.sinks.append(make_sink(name, self.out_dir, ctx))
        self.can_log = self.driver.open_log(self.out_dir / "can.log") if hasattr(self.driver, "open_log") else None
        self.recorder.start(self.metadata())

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
                         "cell": json.dumps(asdict(self.product.cell), sort_keys=True)},
            "config": {"run_id": self.run_id, **{k: json.dumps(v, sort_keys=True) for k, v in cfg.items()}},
        }

    def _emit(self, t: float, record: ev.Record) -> None:
        if self.recorder is not None:
            self.recorder.event(t, record)

    def _frame(self, t: float, hout, tcp, v_r: float, status) -> ev.Frame:
        # Arrays go straight through: the sinks read them element-wise (np.float64 is a float).
        return ev.Frame(
            t=t, q=self.cell.joint_positions(), link_poses=self.cell.link_poses(),
            tcp=tcp, tcp_speed=v_r, hand=self.hand, hand_speed=hout.hand_speed_now,
            safety_range=self._sr_now, separation=status.separation,
            protective_distance=status.stop_distance, speed_override=status.override, human_state=hout.state,
            robot_phase=self.executor.phase, task_states=self.task_state,
        )

    def _estimate(self) -> float:
        from planner.evaluator import run_planner

        try:
            res = run_planner(self.product, "greedy-v1", seed=self.cfg.seed)
            return max(res.makespan_s * 1.3, 10.0)
        except Exception:  # noqa: BLE001 - only a progress-bar estimate
            return 120.0

    def _finish(self, wall0: float, interrupted: bool, reason: str) -> dict[str, Any]:
        if getattr(self, "_summary", None) is not None:
            return self._summary
        wall = time.perf_counter() - wall0
        self.cpu_s = time.process_time() - getattr(self, "_cpu0", time.process_time())
        makespan = getattr(self, "makespan", 0.0) or _clock(self.metrics.steps, self.h)
        summary = self.metrics.summary(
            makespan=makespan, protective_stops=self.monitor.stops,
            time_in_stop_s=self.monitor.time_in_stop_steps * self.h, wall_s=wall, interrupted=interrupted,
            finished=reason == "finished", reason=reason,
            extra={"run_id": self.run_id, "mode": self.product.cell.mode, "setup_s": round(self.setup_s, 6),
                   "can_stats": dict(getattr(self.driver, "stats", {}) or {}),
                   "blocked": sorted(rules.blocked_closure(self.product, self.cap.tasks, self.done))
                   if hasattr(self, "cap") else [],
                   "deadlock": getattr(self, "deadlock", None),
                   **(self.planner.summary_extra() if hasattr(self.planner, "summary_extra") else {}),
                   **(self.supervisor.finish(self) if self.supervisor is not None else {})},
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
            if getattr(self, "can_log", None) is not None:
                try:
                    self.can_log.close()
                except OSError as exc:
                    if not is_disk_full(exc):
                        raise
                    summary["incomplete"] = True
            for bus in (self.bus, self.emu_bus):
                if bus is not None:
                    bus.shutdown()
            if hasattr(self.human, "terminate"):
                self.human.terminate()
            if self.out_dir is not None:
                self._write_summary(summary)
        self._summary = summary
        return summary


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


def _clock(n: int, h: float) -> float:
    """Simulated time of step ``n``: from the integer counter, rounded to the nanosecond so that logged
    times read as the grid they are (0.29 s, not 0.29000000000000004 s)."""
    return round(n * h, 9)
