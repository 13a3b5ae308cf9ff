"""Recompute a run's KPIs from its MCAP log alone.

Every ``summary.json`` key is rebuilt from the logged events on the
simulator's integer step grid (``t = n * h``), mirroring how
:class:`twin.core.metrics.RunMetrics` accumulates them during the run:

- ``assignments``: one entry per ``task_finished`` / ``task_failed``, in the
  order the tasks ended, with the start time the event carries;
- ``rounds``: the ``decision`` records; their latencies (wall clock) come
  from the ``wall_clock`` metadata record, so the messages stay deterministic;
- ``violations``, ``violation_counts`` and ``unsafe_assignments``: the typed
  ``violation`` records (kind, task, worker: ``planner.rules.Violation``);
- ``protective_stops`` and ``time_in_stop_s``: the ``protective_stop``
  on/off edges; a stop that starts at ``t = (k+1) h`` counts the steps
  ``k .. m-1`` when it ends at ``(m+1) h`` (the monitor counts the step
  whose check started the stop, not the one that ended it);
- ``idle_time_s``: a worker is idle in step ``n`` when it has no task and
  some task is neither done nor in progress, exactly the twin's rule;
- ``prediction_error_m``: the ``standby`` records;
- ``can_frames``: the number of ``/can`` messages.

Three KPIs are integrated over every 10 ms step inside the twin and the log
only samples the cell at 20 Hz: ``safety_index`` (001 Eq. 12),
``min_separation_m`` and ``hand_path_length_m``. For these, and for the
driver's counters (``can_errors``, ``can_stats``), the review takes the
value of the final ``/kpi`` record (``"final": true``) that the twin writes
when a run closes, and shows a 20 Hz re-estimate beside it as a
cross-check. A log without that record (a run killed hard) gets the
estimates, marked as such. The wall-clock KPIs (``wall_s``, ``rtf``,
``planner_latency_ms``) come from the ``wall_clock`` metadata record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.rules import Violation, ViolationKind, count_by_kind
from twin.review.log import RunLog

# The twin's unsafe_assignments: a task given to a worker that may never do it (planner.rules kinds).
UNSAFE_ASSIGNMENT_KINDS = ("hazardous_to_human", "rusted_to_robot", "ability", "out_of_range")

# Where each value comes from, shown in the report.
FROM_EVENTS = "events"
FROM_CAN = "/can"
FROM_FINAL = "final /kpi"
FROM_WALL = "wall_clock metadata"
ESTIMATE = "20 Hz estimate"

STEP_INTEGRATED = ("safety_index", "min_separation_m", "hand_path_length_m")
RECORDED_ONLY = ("wall_s", "rtf", "can_errors", "can_stats")  # measured outside the step grid


@dataclass
class Kpis:
    """Recomputed KPIs, the source of each, and 20 Hz cross-checks of the step-integrated ones."""

    values: dict[str, Any]
    sources: dict[str, str]
    estimates: dict[str, float | None] = field(default_factory=dict)
    mismatches: list[str] = field(default_factory=list)


def _r6(x: float) -> float:
    return round(float(x), 6)


def _steps(t: float, h: float) -> int:
    return int(round(t / h))


def assignments(log: RunLog) -> list[dict[str, Any]]:
    """``{task, worker, start_s, end_s, outcome}`` per attempt, in end order; a failure adds ``reason``."""
    out = []
    for e in log.of_kind("task_finished", "task_failed"):
        entry = {"task": e["task"], "worker": e["worker"], "start_s": _r6(e["start_s"]), "end_s": _r6(e["t_s"]),
                 "outcome": "done" if e["kind"] == "task_finished" else "failed"}
        if e["kind"] == "task_failed":
            entry["reason"] = str(e.get("reason", "failed"))
        out.append(entry)
    return out


def latencies(log: RunLog) -> list[float] | None:
    """Planner latency per round [ms]: the ``wall_clock`` metadata record, or (older logs) the decisions."""
    wall = log.wall_clock.get("planner_latency_ms")
    if isinstance(wall, list):
        return wall
    decisions = log.of_kind("decision")
    if decisions and all("latency_ms" in e for e in decisions):
        return [e["latency_ms"] for e in decisions]
    return None


def rounds(log: RunLog) -> list[dict[str, Any]]:
    """``{round, t_s, decision, preview, cost, latency_ms, predicted_human}`` per planning round.

    ``latency_ms`` is left out when the log holds no wall-clock record.
    """
    lat = latencies(log)
    out = []
    for i, e in enumerate(log.of_kind("decision")):
        r = {"round": e["round"], "t_s": _r6(e["t_s"]), "decision": e["decision"], "preview": e["preview"],
             "cost": e["cost"]}
        if lat is not None and i < len(lat):
            r["latency_ms"] = lat[i]
        r["predicted_human"] = e.get("predicted_human")
        out.append(r)
    return out


def violations(log: RunLog) -> list[dict[str, Any]]:
    """The typed ``violation`` records as ``planner.rules.Violation`` JSON: the kind is the record's ``rule``; a
    safety violation keeps the pair it names (``human_part``, ``robot_link``)."""
    out = []
    for e in log.of_kind("violation"):
        v = Violation(ViolationKind(e["rule"]), e["t_s"], e.get("task"), e.get("worker"), e["detail"]).to_json()
        if e.get("human_part") is not None:
            v["human_part"], v["robot_link"] = e["human_part"], e.get("robot_link")
        out.append(v)
    return out


def stop_intervals(log: RunLog) -> list[tuple[float, float | None]]:
    """Protective stops as ``(start_s, end_s)``; ``end_s`` is None for a stop still on at the end."""
    return stop_intervals_of(log.of_kind("protective_stop"))


def stop_intervals_of(stops) -> list[tuple[float, float | None]]:
    """:func:`stop_intervals` of ``protective_stop`` records (``t_s``, ``active``) in their order."""
    out: list[tuple[float, float | None]] = []
    start = None
    for e in stops:
        if e["active"] and start is None:
            start = e["t_s"]
        elif not e["active"] and start is not None:
            out.append((start, e["t_s"]))
            start = None
    if start is not None:
        out.append((start, None))
    return out


def total_steps(log: RunLog) -> int:
    h = log.macro_step
    fin = log.last("run_finished")
    if fin is not None:
        return _steps(fin["t_s"], h)
    t = log.kpi["t_s"]
    return _steps(float(t[-1]), h) if len(t) else 0


def idle_time(log: RunLog, n_steps: int, n_tasks: int) -> dict[str, float]:
    """Idle seconds per worker on the step grid (see the module docstring)."""
    h = log.macro_step
    active = {w: np.zeros(n_steps, dtype=bool) for w in ("human", "robot")}
    in_progress = np.zeros(n_steps, dtype=np.int64)
    done_at = np.zeros(n_steps + 1, dtype=np.int64)  # done_at[n]: tasks finished at t = n h
    open_: dict[str, int] = {}
    for e in log.events:
        k = e.get("kind")
        if k == "task_started":
            open_[e["worker"]] = _steps(e["t_s"], h)
        elif k in ("task_finished", "task_failed"):
            s = open_.pop(e["worker"], _steps(e["start_s"], h))
            end = min(_steps(e["t_s"], h), n_steps)
            active[e["worker"]][s:end] = True
            in_progress[s:end] += 1
            if k == "task_finished":
                done_at[end] += 1
    for w, s in open_.items():  # still busy when the run stopped
        active[w][s:] = True
        in_progress[s:] += 1
    done_by = np.cumsum(done_at)[:n_steps]  # finished at or before the start of step n
    remaining = (n_tasks - done_by - in_progress) > 0
    return {w: _r6(int(np.count_nonzero(~active[w] & remaining)) * h) for w in ("human", "robot")}


def time_in_stop(log: RunLog, n_steps: int) -> float:
    h = log.macro_step
    steps = 0
    for start, end in stop_intervals(log):
        k = _steps(start, h) - 1
        m = _steps(end, h) - 1 if end is not None else n_steps
        steps += max(0, m - k)
    return _r6(steps * h)


def hold_weights(log: RunLog) -> np.ndarray:
    """How long each /kpi sample holds: until the next one, the last until the run ended. The twin writes a
    sample at 20 Hz only while something changes (one at the start of a quiet stretch), so a plain mean
    over the samples would under-weigh the quiet stretches."""
    t = np.asarray(log.kpi["t_s"], dtype=float)
    if not len(t):
        return t
    fin = log.last("run_finished")
    end = max(float(fin["t_s"]) if fin is not None else float(t[-1]) + 0.05, float(t[-1]))
    w = np.diff(np.append(t, end))
    return w if w.sum() > 0 else np.ones_like(t)


def estimates(log: RunLog) -> dict[str, float | None]:
    """Re-estimates of the step-integrated KPIs from the 20 Hz /kpi samples, each held until the next
    (``None`` without samples)."""
    sep = log.kpi["separation_m"]
    # 001 Eq. (12)'s D is the hand to the end effector (the hand-only separation beside the whole body's).
    d = log.kpi["hand_separation_m"] if "hand_separation_m" in log.kpi else sep
    sr = log.kpi["safety_range_m"]
    out: dict[str, float | None] = {"safety_index": None, "min_separation_m": None, "hand_path_length_m": None}
    if len(sep):
        w = hold_weights(log)
        out["safety_index"] = _r6(float(np.sum(w * sr / np.maximum(d, 1e-3)) / np.sum(w)))  # 001 Eq. (12)
        out["min_separation_m"] = _r6(np.min(sep))
    hand = np.array([s.frames["hand"] for s in log.tf if "hand" in s.frames])
    if len(hand) > 1:
        out["hand_path_length_m"] = _r6(np.sum(np.linalg.norm(np.diff(hand, axis=0), axis=1)))
    return out


def recompute(log: RunLog) -> Kpis:
    """All ``summary.json`` keys from the MCAP (see the module docstring for each key's source)."""
    started = log.first("run_started") or {}
    fin = log.last("run_finished") or {}
    final = log.final_kpi or {}
    n_tasks = len(log.scenario_raw.get("task", []))
    n = total_steps(log)
    h = log.macro_step
    asg = assignments(log)
    rnd = rounds(log)
    vio = violations(log)
    done_ends = [a["end_s"] for a in asg if a["outcome"] == "done"]
    reason = fin.get("reason", "no run_finished record")
    finished = reason == "finished"
    makespan = max(done_ends) if finished and done_ends else n * h
    v: dict[str, Any] = {
        "scenario": started.get("scenario", log.scenario_meta.get("name")),
        "planner": started.get("planner", log.config.get("planner")),
        "predictor": started.get("predictor", log.config.get("predictor")),
        "seed": started.get("seed", log.config.get("seed")),
        "makespan_s": _r6(makespan),
        "safety_index": None,
        "assignments": asg,
        "rounds": rnd,
        "violations": vio,
        "violation_counts": count_by_kind(vio),
        "min_separation_m": None,
        "protective_stops": sum(1 for e in log.of_kind("protective_stop") if e["active"]),
        "time_in_stop_s": time_in_stop(log, n),
        "unsafe_assignments": sum(1 for x in vio if x["kind"] in UNSAFE_ASSIGNMENT_KINDS),
        "idle_time_s": idle_time(log, n, n_tasks),
        "hand_path_length_m": None,
        "prediction_error_m": [{"round": e["round"], "task": e["task"],
                                "error_m": None if e.get("error_m") is None else _r6(e["error_m"])}
                               for e in log.of_kind("standby")],
        "planner_latency_ms": latencies(log),
        "tasks_done": sum(1 for a in asg if a["outcome"] == "done"),
        "tasks_failed": sum(1 for a in asg if a["outcome"] != "done"),
        "can_frames": len(log.can),
        "can_errors": None,
        "sim_time_s": _r6(n * h),
        "wall_s": None,
        "rtf": None,
        "finished": finished,
        "interrupted": bool(fin.get("interrupted", True)),
        "end_reason": reason,
        "run_id": log.config.get("run_id", started.get("run_id")),
        "mode": started.get("mode", log.cell.get("mode")),
        "can_stats": None,
    }
    src = {k: FROM_EVENTS for k in v}
    src["can_frames"] = FROM_CAN
    wall = log.wall_clock
    if "planner_latency_ms" in wall:
        src["planner_latency_ms"] = FROM_WALL
    est = estimates(log)
    for k in STEP_INTEGRATED:
        if k in final:
            v[k], src[k] = final[k], FROM_FINAL
        else:
            v[k], src[k] = est[k], ESTIMATE
    for k in RECORDED_ONLY:
        if k in wall:
            v[k], src[k] = wall[k], FROM_WALL
        elif k in final:
            v[k], src[k] = final[k], FROM_FINAL
        else:
            src[k] = "not in log"
    if v["planner_latency_ms"] is None:
        src["planner_latency_ms"] = "not in log"
    # Any other wall-clock figure the twin records (keys added later) is shown as it is.
    for k, x in wall.items():
        if k not in v:
            v[k], src[k] = x, FROM_WALL
    # Anything else the final record carries (keys added later) is shown as it is.
    for k, x in final.items():
        if k not in v and k not in ("final", "t_s"):
            v[k], src[k] = x, FROM_FINAL
    mismatches = []
    for k, x in final.items():
        mine = v.get(k)
        if k == "rounds":  # the final record leaves the wall-clock latencies out
            mine = [{a: b for a, b in r.items() if a != "latency_ms"} for r in mine]
            x = [{a: b for a, b in r.items() if a != "latency_ms"} for r in x]
        if src.get(k) in (FROM_EVENTS, FROM_CAN) and x != mine:
            mismatches.append(k)
    if fin and abs(fin.get("makespan_s", makespan) - makespan) > 1e-6:
        mismatches.append("makespan_s (run_finished)")
    return Kpis(v, src, est, mismatches)
