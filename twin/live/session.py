"""The supervisor gate: human-on-the-loop control of a running twin.

The orchestrator calls two methods of the :class:`Supervision` it is given:

- ``tick(twin, t)`` once per macro step: applies the commands that arrived
  (from the live server's threads), paces simulated time to the wall clock
  (``speed``), and answers whether the cell is paused. A paused cell keeps
  its clock, its operator and its recording running, but starts no round and
  holds the robot (speed override 0), so the log shows the pause as simulated
  time in which no round starts and the robot makes no progress (a decision
  already pending when the pause comes may still be approved: an operator task
  then starts, a robot task waits at override 0).
- ``gate(twin, assignments, state, t)`` between the planner's decision and its
  dispatch: the pending decision is approved, vetoed or reassigned. With
  ``supervise`` every round waits for a verdict (``timeout_s``, then the
  default action); otherwise a decision goes ahead unless vetoed within
  ``veto_window_s`` (default 0: it goes ahead at once). A vetoed task goes back
  to the pool and the planner hears it through ``observe`` as a failure of
  that worker; a reassign is admitted only if the cell's rules allow it.

Every command, accepted or refused, becomes a ``SupervisorAction`` on the
run's event stream (``/supervisor`` in MCAP) stamped with simulated time, with
the client's address and ``origin`` (``loopback``, ``token``, or ``shared``
for a refused client beyond loopback without the token, ``twin.live.access``);
the wall-clock moment and the client's port go to the ``supervisor_wall_clock``
metadata record (both vary from run to run).
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections import Counter
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from typing import Any

from planner import rules
from planner.domain import Assignment
from twin.core.events import SupervisorAction
from twin.live.access import is_loopback
from twin.live.params import PARAMS, check

OPS = ("approve", "veto", "reassign", "pause", "resume", "hazard", "param", "whatif")


@dataclass(frozen=True)
class LiveOptions:
    bind: str = "127.0.0.1"
    port: int = 8765
    speed: float = 1.0  # simulated seconds per wall second; 0 = as fast as it runs
    supervise: bool = False
    timeout_s: float = 30.0  # --supervise: wall seconds a decision waits for a verdict
    default_action: str = "approve"  # when it expires: approve or veto
    veto_window_s: float = 0.0  # without --supervise: wall seconds to veto a decision before it goes ahead
    rerun_port: int = 9876  # Rerun gRPC server for a live viewer on the bind address; 0: none
    control_token: str | None = field(default=None, repr=False)  # beyond loopback: control after /supervisor/login

    @property
    def shared(self) -> bool:
        return not is_loopback(self.bind)

    @property
    def access(self) -> str:
        if not self.shared:
            return "loopback"
        return "shared, control with the token" if self.control_token else "shared read-only"


@dataclass(frozen=True)
class SupervisorCommand(SupervisorAction):
    """A ``SupervisorAction`` with where it came from: the client's IP address (its port, which varies, is in
    ``supervisor_wall_clock``) and ``origin``: ``loopback``, ``token`` (beyond loopback, after
    ``/supervisor/login``) or ``shared`` (beyond loopback without the token: always refused). None for the
    twin's own (a ``--supervise`` timeout)."""

    address: str | None = None
    origin: str | None = None

    def text(self) -> str:
        s = super().text()
        if self.address is None:
            return s
        head, sep, rest = s.partition(": ")
        return f"{head} ({self.origin} {self.address}){sep}{rest}"


@dataclass(frozen=True)
class Who:
    client_id: int = 0
    client: str = ""
    address: str | None = None
    origin: str | None = None


TWIN = Who(0, "timeout")


@dataclass
class Command:
    op: str
    args: dict[str, Any]
    client_id: int = 0
    client: str = ""
    address: str | None = None
    origin: str | None = None
    port: int | None = None
    denied: str | None = None  # refused before it came here (twin.live.access): recorded as refused, not applied
    received: float = field(default_factory=time.perf_counter)
    reply: Future = field(default_factory=Future)


class Supervision:
    """Owned by one run; commands come from any thread, everything else runs on the twin's thread."""

    def __init__(self, options: LiveOptions):
        self.opts = options
        self.commands: queue.Queue[Command] = queue.Queue()
        self.paused = False
        self.pause_until: float | None = None
        self.pause_by = TWIN
        self.hazardous: dict[str, Who] = {}
        self.pending: dict[str, Any] | None = None
        self.counts: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()
        self.by_client: dict[tuple[str, str], Counter[str]] = {}  # (address, origin) -> accepted / refused
        self.logins: Counter[str] = Counter()
        self.questions: Counter[str] = Counter()  # /supervisor/whatif asked (accepted) or refused
        self.seq = 0
        self.wall: list[dict[str, Any]] = []
        self.publish = None  # server hook: publish(topic, payload) for live-only prompts
        self.server = None  # the LiveServer mirroring the MCAP
        self.rerun_serve: tuple[str, int] | None = None  # (bind, port) of the Rerun gRPC server
        self.closed = False
        self._twin = None
        self._t = 0.0
        self._wall0: float | None = None  # the pacing anchor (moves after waits and speed changes)
        self._wall_start: float | None = None  # the first tick: origin of supervisor_wall_clock's wall_s
        self._sim0 = 0.0
        self._speed = options.speed
        self._lock = threading.Lock()

    # -- from other threads -------------------------------------------------------------
    def submit(self, op: str, args: dict[str, Any] | None = None, client_id: int = 0, client: str = "", *,
               address: str | None = None, origin: str | None = None, port: int | None = None,
               denied: str | None = None) -> Future:
        cmd = Command(op, dict(args or {}), client_id, client, address, origin, port, denied)
        with self._lock:
            if self.closed:
                cmd.reply.set_result({"ok": False, "detail": "the run has ended"})
            else:
                self.commands.put(cmd)
        return cmd.reply

    def parameters(self) -> dict[str, float]:
        port = self._twin
        if port is None:
            return {}
        return {name: port.parameter(spec.field) for name, spec in PARAMS.items()}

    # -- wiring ---------------------------------------------------------------------------
    def attach(self, twin) -> None:
        """Supervise ``twin``: it calls this object's hooks with its narrow port (twin.core.components.port), the
        only handle this object keeps of it."""
        self._twin = twin.attach_supervisor(self)
        self._twin.keep_round_snapshots()  # /supervisor/whatif forks the run from before the pending round

    # -- the orchestrator's hooks -----------------------------------------------------------
    def tick(self, twin, t: float) -> bool:
        """Once per macro step, before the round: commands, pacing, pause. True while paused."""
        self._t = t
        if self._wall0 is None:
            self._wall0, self._sim0 = time.perf_counter(), t
            self._wall_start = self._wall0
            self._tap(twin)
        self._drain(twin, t)
        if self.paused:
            twin.hold_still(t)  # standing still is what a pause asks for: not a stall for the liveness watchdog
        if self.paused and self.pause_until is not None and t >= self.pause_until - 1e-9:
            self._resume(twin, t, self.pause_by, "after the pause's simulated duration")
        # Unpaced (speed 0) runs as fast as it can, but a pause then runs on the wall clock: it would race
        # through simulated time otherwise.
        speed = self.opts.speed if self.opts.speed > 0 or not self.paused else 1.0
        if speed != self._speed:
            self._wall0, self._sim0, self._speed = time.perf_counter(), t, speed
        if speed > 0:
            while True:
                ahead = self._wall0 + (t - self._sim0) / speed - time.perf_counter()
                if ahead <= 0:
                    break
                time.sleep(min(ahead, 0.02))
                self._drain(twin, t)
        return self.paused

    def gate(self, twin, assignments: list[Assignment], state, t: float) -> tuple[list[Assignment], list[Assignment]]:
        """The pending decision -> (dispatched, vetoed)."""
        self._drain(twin, t)
        verdicts: dict[str, tuple[str, Assignment]] = {}
        for a in assignments:
            if a.worker == "human" and a.task in self.hazardous:
                self._record(twin, t, self.hazardous[a.task], "veto", True, "task marked hazardous by the supervisor",
                             round=state.round, task=a.task, worker=a.worker)
                verdicts[a.task] = ("veto", a)
        live = [a for a in assignments if a.task not in verdicts]
        wait = self.opts.timeout_s if self.opts.supervise else self.opts.veto_window_s
        if live and wait > 0:
            self.pending = {"round": state.round, "t": t, "assignments": live, "verdicts": verdicts,
                            "free": list(state.free_workers()), "state": state}
            waited0 = time.perf_counter()
            deadline = waited0 + wait
            next_prompt = 0.0
            while any(a.task not in verdicts for a in live):
                now = time.perf_counter()
                if now >= deadline:
                    break
                if now >= next_prompt:
                    self._prompt(twin, t, deadline - now)
                    next_prompt = now + 0.25
                self._drain(twin, t, block=min(0.05, deadline - now))
            self.pending = None
            if self._wall0 is not None:  # waiting for a person is not simulated time: do not catch up after it
                self._wall0 += time.perf_counter() - waited0
            for a in live:
                if a.task in verdicts:
                    continue
                if self.opts.supervise:
                    action = self.opts.default_action
                    self._record(twin, t, TWIN, "timeout", True,
                                 f"no verdict within {wait:g} s: default {action}",
                                 round=state.round, task=a.task, worker=a.worker, value=action)
                    verdicts[a.task] = (action, a)
                else:
                    verdicts[a.task] = ("approve", a)
        go, vetoed = [], []
        for a in assignments:
            action, b = verdicts.get(a.task, ("approve", a))
            (vetoed if action == "veto" else go).append(b)
        return go, vetoed

    def finish(self, twin) -> dict[str, Any]:
        """At the end of the run: refuse what is still queued; counts for summary.json; wall clock to metadata."""
        with self._lock:
            self.closed = True
        while True:
            try:
                cmd = self.commands.get_nowait()
            except queue.Empty:
                break
            cmd.reply.set_result({"ok": False, "detail": "the run has ended"})
        twin.metadata("supervisor_wall_clock", {"actions": json.dumps(self.wall)})
        by_origin: Counter[str] = Counter()
        for (_addr, origin), n in self.by_client.items():
            by_origin[origin] += n["accepted"]
        return {"supervisor": {
            "interventions": int(sum(self.counts.values())),
            "by_action": dict(sorted(self.counts.items())),
            "refused": int(sum(self.refused.values())),
            "refused_by_action": dict(sorted(self.refused.items())),
            "mode": "supervise" if self.opts.supervise else f"veto window {self.opts.veto_window_s:g} s",
            "access": self.opts.access,
            "by_origin": {k: v for k, v in sorted(by_origin.items()) if v},
            "clients": [{"address": addr, "origin": origin, "interventions": n["accepted"], "refused": n["refused"]}
                        for (addr, origin), n in sorted(self.by_client.items())],
            **({"logins": {"accepted": self.logins["accepted"], "refused": self.logins["refused"]}}
               if self.opts.shared else {}),
            **({"whatif": {"asked": self.questions["accepted"], "refused": self.questions["refused"]}}
               if sum(self.questions.values()) else {}),
        }}

    # -- commands (twin thread) --------------------------------------------------------------
    def _drain(self, twin, t: float, block: float = 0.0) -> None:
        twin.check_interrupt()  # a waiting supervisor gate still answers Ctrl-C within one slice
        while True:
            try:
                cmd = self.commands.get(timeout=block) if block > 0 else self.commands.get_nowait()
            except queue.Empty:
                return
            block = 0.0
            try:
                result = self._handle(twin, t, cmd)
            except Exception as exc:  # noqa: BLE001 - a bad request must not stop the run
                result = {"ok": False, "detail": f"{type(exc).__name__}: {exc}"}
            wall = {"seq": self.seq, "wall_s": round(time.perf_counter() - (self._wall_start or 0.0), 6),
                    "latency_s": round(time.perf_counter() - cmd.received, 6)}
            if cmd.port is not None:
                wall["peer"] = f"{cmd.address}:{cmd.port}"
            self.wall.append(wall)
            cmd.reply.set_result(result)

    def _handle(self, twin, t: float, cmd: Command) -> dict[str, Any]:
        op, a = cmd.op, cmd.args
        who = Who(cmd.client_id, cmd.client or str(a.get("client", "")), cmd.address, cmd.origin)
        if cmd.denied is not None:
            rnd, tid = a.get("round"), a.get("task")
            return self._refuse(twin, t, who, op if op in OPS or op == "login" else "?", cmd.denied,
                                round=rnd if isinstance(rnd, int) and not isinstance(rnd, bool) else None,
                                task=None if tid is None else str(tid),
                                worker=a.get("worker") if a.get("worker") in ("human", "robot") else None,
                                value=a.get("value", a.get("for_s")),
                                pname=str(a["name"]) if op == "param" and "name" in a else None)
        if op == "login":  # checked by the server (twin.live.access): only the grant is recorded here
            return self._record(twin, t, who, "login", True, "control granted with the token")
        if op not in OPS:
            return self._refuse(twin, t, who, op or "?", f"unknown command {op!r} (one of {', '.join(OPS)})")
        if op == "whatif":
            return self._whatif(twin, t, who, a)
        if op == "param":
            pname = str(a.get("name", ""))
            value, why = check(pname, a.get("value"), self.parameters())
            if value is None:
                return self._refuse(twin, t, who, "param", why, task=None, value=a.get("value"), pname=pname)
            self._set_param(twin, pname, value)
            return self._record(twin, t, who, "param", True, f"{pname} = {value:g} {PARAMS[pname].unit}",
                                value=value)
        if op == "pause":
            if self.paused:
                return self._refuse(twin, t, who, "pause", "already paused")
            for_s = a.get("for_s")
            if for_s is not None and (isinstance(for_s, bool) or not isinstance(for_s, (int, float)) or for_s <= 0):
                return self._refuse(twin, t, who, "pause", f"for_s must be a positive number, got {for_s!r}")
            self.paused, self.pause_by = True, who
            self.pause_until = None if for_s is None else round(t + float(for_s), 9)
            return self._record(twin, t, who, "pause", True,
                                "" if for_s is None else f"for {float(for_s):g} s", value=for_s)
        if op == "resume":
            if not self.paused:
                return self._refuse(twin, t, who, "resume", "not paused")
            return self._resume(twin, t, who, "")
        if op == "hazard":
            tid = str(a.get("task", ""))
            if tid not in twin.product.ids:
                return self._refuse(twin, t, who, "hazard", f"no task {tid!r}", task=tid)
            if tid in twin.done:
                return self._refuse(twin, t, who, "hazard", f"task {tid} is already done", task=tid)
            self.hazardous.setdefault(tid, who)
            out = self._record(twin, t, who, "hazard", True, "the operator may no longer do it", task=tid)
            p = self.pending
            if p is not None:
                for x in p["assignments"]:
                    if x.task == tid and x.worker == "human" and tid not in p["verdicts"]:
                        self._record(twin, t, who, "veto", True, "task marked hazardous by the supervisor",
                                     round=p["round"], task=tid, worker="human")
                        p["verdicts"][tid] = ("veto", x)
            return out
        # approve / veto / reassign: about the pending decision
        p = self.pending
        tid = a.get("task")
        rnd = a.get("round")
        if p is None:
            return self._refuse(twin, t, who, op, "no decision is pending", round=rnd, task=tid)
        if rnd is not None and rnd != p["round"]:
            return self._refuse(twin, t, who, op, f"round {rnd} is not pending (round {p['round']} is)",
                                round=rnd, task=tid)
        open_ = [x for x in p["assignments"] if x.task not in p["verdicts"]]
        targets = open_ if tid is None else [x for x in open_ if x.task == str(tid)]
        if not targets:
            return self._refuse(twin, t, who, op, f"task {tid} is not in the pending decision or already decided",
                                round=p["round"], task=tid)
        if op == "reassign":
            if tid is None:
                return self._refuse(twin, t, who, op, "reassign needs a task", round=p["round"])
            x = targets[0]
            worker = str(a.get("worker") or ("human" if x.worker == "robot" else "robot"))
            why = self._reassign_problem(twin, p, x, worker)
            if why:
                return self._refuse(twin, t, who, op, why, round=p["round"], task=x.task, worker=worker)
            p["verdicts"][x.task] = ("reassign", Assignment(x.task, worker))  # type: ignore[arg-type]
            return self._record(twin, t, who, op, True, f"{x.worker} -> {worker}", round=p["round"],
                                task=x.task, worker=worker)
        out: dict[str, Any] = {}
        for x in targets:
            p["verdicts"][x.task] = (op, x)
            out = self._record(twin, t, who, op, True, "", round=p["round"], task=x.task, worker=x.worker)
        return out

    def _reassign_problem(self, twin, p: dict[str, Any], x: Assignment, worker: str) -> str:
        """The cell's rule book (``planner.rules.admission``) for the new pair, as if the planner had proposed it;
        a supervisor's hazard mark counts as the task's own ``hazardous`` flag (000 Eq. 6)."""
        if worker not in ("human", "robot"):
            return f"unknown worker {worker!r}"
        if worker == x.worker:
            return f"task {x.task} is already assigned to the {worker}"
        cell = twin.product.cell
        if x.task in self.hazardous:
            kind = rules.ability_problem(worker, replace(twin.product.task(x.task), hazardous=True), cell)
            if kind is not None:
                return f"the cell's rules forbid it: {kind.value} (task marked hazardous by the supervisor)"
        state = p["state"]
        taken = [y for y in p["assignments"] if y.task != x.task
                 and p["verdicts"].get(y.task, ("approve",))[0] != "veto"]
        v = rules.admission(twin.product, state, worker, x.task, taken=taken, blocked=state.blocked)
        if v is not None:
            return f"the cell's rules forbid it: {v.kind.value}: {v.detail}"
        return ""

    def _whatif(self, twin, t: float, who: Who, a: dict[str, Any]) -> dict[str, Any]:
        """The pending decision's alternatives, each rolled forward in a fork of the run (recording off): the
        supervisor sees each one's consequence before its verdict. Without ``alternatives``: the decision as
        proposed, then each proposed assignment left out (that worker waits). A question, not an
        intervention: recorded on /supervisor, not counted among the interventions."""
        p = self.pending
        if p is None:
            return self._refuse(twin, t, who, "whatif", "no decision is waiting for a verdict")
        rnd = a.get("round", p["round"])
        if rnd != p["round"]:
            return self._refuse(twin, t, who, "whatif", f"round {rnd} is not the pending round {p['round']}")
        horizon = a.get("horizon_s")
        if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, (int, float))
                                    or not horizon > 0):
            return self._refuse(twin, t, who, "whatif", f"horizon_s must be a positive number, got {horizon!r}")
        proposed = list(p["assignments"])
        raw = a.get("alternatives")
        if raw is None:
            alts = [proposed] + [[x for x in proposed if x is not y] for y in proposed]
        else:
            alts, why = _alternatives(raw)
            if alts is None:
                return self._refuse(twin, t, who, "whatif", why)
        state = p["state"]
        for alt in alts:
            taken: list[Assignment] = []
            for x in alt:
                v = rules.admission(twin.product, state, x.worker, x.task, taken=taken, blocked=state.blocked)
                if v is not None:
                    return self._refuse(twin, t, who, "whatif", f"{x.task}->{x.worker}: {v.kind.value}: {v.detail}",
                                        task=x.task, worker=x.worker)
                taken.append(x)
        wall = time.perf_counter()
        branches = twin.whatif(alts, None if horizon is None else float(horizon))
        if self._wall0 is not None:  # the supervisor's thinking time is not simulated time
            self._wall0 += time.perf_counter() - wall
        out = [{"assignments": [{"task": x.task, "worker": x.worker} for x in alt], **k}
               for alt, k in zip(alts, branches, strict=True)]
        detail = "; ".join(
            f"[{', '.join(f'{x.task}->{x.worker}' for x in alt) or 'wait'}]: {k['makespan_to_go_s']:.1f} s to go, "
            f"{k['protective_stops']} stops" for alt, k in zip(alts, branches, strict=True))
        reply = self._record(twin, t, who, "whatif", True, detail, round=p["round"])
        return {**reply, "branches": out,
                "horizon_s": horizon}

    def _resume(self, twin, t: float, who: Who, detail: str) -> dict[str, Any]:
        self.paused, self.pause_until = False, None
        return self._record(twin, t, who, "resume", True, detail)

    def _set_param(self, twin, pname: str, value: float) -> None:
        field_ = PARAMS[pname].field
        twin.set_parameter(field_, value)  # which safety range applies stays the rule book's (planner.rules)

    def _prompt(self, twin, t: float, left_s: float) -> None:
        """Live-only: the decision waiting for a verdict, with what a supervisor needs to judge it."""
        if self.publish is None or self.pending is None:
            return
        p = self.pending
        st = p["state"]
        hand = list(st.workers["human"].position)
        tool = list(st.workers["robot"].position)
        self.publish("/supervisor/pending", {
            "round": p["round"], "t_s": p["t"], "hand": hand, "tool": tool,
            "separation_m": round(sum((a - b) ** 2 for a, b in zip(hand, tool, strict=True)) ** 0.5, 6),
            "free": p["free"], "supervise": self.opts.supervise, "seconds_left": round(left_s, 3),
            "assignments": [{"task": a.task, "worker": a.worker, "position": list(twin.product.task(a.task).position),
                             "decided": a.task in p["verdicts"]} for a in p["assignments"]],
            "parameters": self.parameters(), "paused": self.paused,
        })

    def _refuse(self, twin, t, who: Who, action, detail, *, round=None, task=None, worker=None, value=None,
                pname=None) -> dict[str, Any]:
        if pname:
            detail = detail if detail.startswith(pname) else f"{pname}: {detail}"
        return self._record(twin, t, who, action, False, detail, round=round, task=task, worker=worker,
                            value=value)

    def _record(self, twin, t, who: Who, action, accepted, detail, *, round=None, task=None, worker=None,
                value=None) -> dict[str, Any]:
        self.seq += 1
        outcome = "accepted" if accepted else "refused"
        if action == "login":  # not an intervention: counted apart
            self.logins[outcome] += 1
        elif action == "whatif":  # a question, not an intervention
            self.questions[outcome] += 1
        else:
            (self.counts if accepted else self.refused)[action] += 1
            if who.origin is not None:
                self.by_client.setdefault((str(who.address), who.origin), Counter())[outcome] += 1
        rec = SupervisorCommand(seq=self.seq, client_id=int(who.client_id), client=str(who.client), action=action,
                                accepted=bool(accepted), detail=str(detail), round=round,
                                task=None if task is None else str(task), worker=worker, value=value,
                                address=who.address, origin=who.origin)
        twin.emit(t, rec)
        return {"ok": bool(accepted), "detail": str(detail), "seq": self.seq, "t_s": t, "action": action}

    def _tap(self, twin) -> None:
        """Mirror every MCAP message to the live server (the same topics, schemas and bytes)."""
        if self.server is not None:
            twin.tap(self.server.mirror)


def _alternatives(raw: Any) -> tuple[list[list[Assignment]] | None, str]:
    """``[[{"task", "worker"}, ...], ...]`` -> assignments per alternative, or (None, why)."""
    if not isinstance(raw, list) or not raw or len(raw) > 8:
        return None, "alternatives: expected a list of 1 to 8 decisions"
    out = []
    for i, alt in enumerate(raw):
        if not isinstance(alt, list):
            return None, f"alternatives[{i}]: expected a list of {{task, worker}}"
        one = []
        for x in alt:
            if not isinstance(x, dict) or not isinstance(x.get("task"), str) or x.get("worker") not in ("human",
                                                                                                          "robot"):
                return None, f"alternatives[{i}]: each entry needs task and worker (human or robot), got {x!r}"
            one.append(Assignment(x["task"], x["worker"]))
        out.append(one)
    return out, ""
