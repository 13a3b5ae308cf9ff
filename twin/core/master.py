"""The master loop: one turn per macro step, over the components of the run.

The twin is a wired diagram of components (:mod:`twin.core.components`, wired and checked by
:mod:`twin.core.diagram`): ``human`` (the FMU), ``robot`` (cell, executor, motion), ``screwdriver`` (the
CAN link), ``safety`` (SSM and the safety range in force), ``round`` (planner and predictor),
``recording`` (the sinks' payloads and rates), ``liveness`` (watchdog, step-aside, deadlock) and the task
``ledger`` (:mod:`twin.core.components.ledger`, which books what happened). The diagram is checked and bound
when the twin is built: each component reads its inputs along its wires and sends its events along them.
The loop below calls each component's own step in a fixed order and reads what it books (the metrics)
through the diagram; the run's state lives in the Context (:mod:`twin.core.context`).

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

The twin owns every seeded generator (human noise through the FMU's ``seed`` parameter,
screwdriver breakaway torques, part removal failures, the planner's seed), so the same scenario,
planner and seed give the same decisions, KPIs and log payloads.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from planner import rules
from planner.base import excluded_tasks
from planner.domain import Assignment, CellState
from planner.rules import Violation
from twin.core import events as ev
from twin.core.components.clock import clock as _clock
from twin.core.components.state import EndReason

# Simulated seconds a vetoed pairing stays out of the rounds when nothing else changes (twin/live/session.py).
VETO_HOLD_S = 5.0

# What Master._tick returns where the run pauses for its caller (not an end reason).
PAUSED = "paused"


@dataclass(frozen=True)
class Forced:
    """A decision a what-if imposes on one round: ``assignments`` replace the planner's (``merge``: only
    for the workers they name, the planner deciding for the others)."""

    assignments: tuple[Assignment, ...]
    merge: bool = False


class Master:
    """The loop of :class:`twin.core.orchestrator.Twin` (which builds the components it steps and holds the
    run's Context): ``_tick`` is one turn at macro step ``self.n``."""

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
            return EndReason.BLOCKED if s.cap.tasks else EndReason.FINISHED
        if n >= self._max_steps:
            return f"{EndReason.TIME_LIMIT} {self.cfg.max_sim_time} s reached"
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
            self.human.sync(t)  # the FMU reaches t with its old inputs before a decision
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
        hand_sep = float(math.dist(self._hand(), tuple(self.robot.sample())))
        status = self._safety(t1)
        if k > 1 and status.stopped:
            self.safety.count_stopped(k - 1)
        self.metrics.step_many(k, status, hand_sep, self._monitored_range(), self.state.idle())
        self.liveness.after_skip(t1)
        self.metrics.can_frames += self.link.skip(n, n + k, h, self.recording.on)
        self.recording.after_skip(n, k, h)
        self._skips += 1

    # -- one macro step -----------------------------------------------------------------
    def _step(self, n: int) -> None:
        """One macro step: each component's own step, in the order of the module docstring; what one needs of
        another it reads along its wires, what the master books (metrics) it reads through the diagram."""
        h = self.h
        s = self.state
        self._executed += 1
        t1 = _clock(n + 1, h)
        # 2. human, seeing the tool where it is at t (one step old at t + h).
        before = self._hand()
        self.human.step(n)
        hand = self._hand()
        moved = math.dist(hand, before)
        self.robot.show_hand()  # the hand's marker and its safety-range sphere
        # 3.-4. robot substeps with last step's override, then the CAN exchange at t + h.
        self.robot.advance(n, s.active["robot"] is not None)
        self.metrics.can_frames += self.link.step(t1, self.recording.on)
        # 5. safety: the whole body against the whole robot (and the hand's point, for its safety range)
        hand_sep = float(math.dist(hand, tuple(self.robot.sample())))
        status = self._safety(t1)
        # Interpenetration counts while the robot's point at the pair moves faster than the monitor's standstill
        # tolerance: a robot stopped for the body that still creeps to rest is the operator walking into it.
        self.metrics.step(status, hand_sep, self._monitored_range(), s.idle(), moved, self.safety.robot_moving())
        self.liveness.clear_the_way(_clock(self.metrics.steps, h))
        # 6. outcomes: the FMU's task count and the robot's outcome end tasks (twin.core.components.ledger)
        self.ledger.after_step(t1)
        # 7. record
        self.recording.after_step(n, h)
        # 8. liveness (twin.core.components.liveness)
        self.liveness.after_step(t1)
        s.task_event = False

    def _safety(self, t1: float):
        """The monitor's check of the body and the arm as they are now (twin.core.cell.proximity, via the safety
        component): its stops go onto the event stream, its violations into the ledger, naming the pair."""
        s = self.state
        status = self.safety.check(self.safety.measure())
        if status.stop_started or status.stop_ended:
            self._emit(t1, ev.ProtectiveStop(status.stopped, status.separation, status.stop_distance,
                                             status.human_part, status.robot_link))
        for kind, detail in status.violations:
            robot_task = s.active["robot"].task.id if s.active["robot"] is not None else None
            self.ledger.violation(Violation(kind, t1, robot_task, "robot", detail), status.separation,
                                  pair=(status.human_part, status.robot_link))
        return status

    # -- rounds ------------------------------------------------------------------------
    def cell_state(self, t: float) -> CellState:
        """What a planner sees at ``t`` (the ledger's view, twin.core.components.ledger)."""
        return self.ledger.cell_state(t)

    def _round(self, t: float) -> None:
        s = self.state
        s.round += 1
        # The round's decision, on the ledger's view of the cell, evaluated along the wire round.decision ->
        # ledger.decision; the supervisor's gate stands between the two.
        r = self._decide(t, s.round, self.forced.pop(s.round, None))
        state = r.state
        free = state.free_workers()
        self._emit(t, ev.RoundStarted(s.round, list(state.remaining), sorted(s.done), free,
                                      list(state.workers["human"].position), list(state.workers["robot"].position),
                                      [f.task for f in s.failures]))
        for v in r.violations:
            self.ledger.violation(v)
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
            self.ledger.dispatch(a, t, r.predicted if a.worker == "human" else None, r.predicted_direction)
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
            self.ledger.vetoed(a, t)
        return go, vetoed
