"""Branches of a pending decision: each alternative rolled forward in a fork of the run, recording off.

The live supervisor's ``/supervisor/whatif`` and a planner that looks ahead (``lookahead-v1``, through
:class:`BranchOffer`) ask this of the twin. The run keeps a snapshot before every round
(``Twin.keep_round_snapshot``); one branch twin, built at the first question and restored for every later
one (``Twin.branch_twin``), takes each alternative as the round's decision (``Forced``) and runs on.
"""

from __future__ import annotations

import math
from typing import Any

from twin.errors import UserError


class BranchError(UserError):
    """A question that cannot be asked of the run now (no decision pending); one line."""


class BranchOffer:
    """What the twin offers a planner that looks ahead (``attach_twin``): the pending round's branches."""

    def __init__(self, twin) -> None:
        self._twin = twin

    def branches(self, alternatives, horizon_s: float | None = None) -> list[dict[str, Any]]:
        return branch_kpis(self._twin, alternatives, horizon_s)


def branch_kpis(twin, alternatives, horizon_s: float | None = None) -> list[dict[str, Any]]:
    """Each alternative decision for the round being decided, rolled forward from the snapshot taken before
    it (``twin.round_snapshot``; ``keep_round_snapshot`` must be on) in one reused branch twin, recording
    off, for ``horizon_s`` simulated seconds or to the end. Per alternative: ``makespan_to_go_s`` (to the end,
    or the horizon plus the rest's kinematic estimate when cut short), ``protective_stops``,
    ``time_in_stop_s``, ``violations``, ``tasks_done`` -- all counted from the fork on -- and ``finished``."""
    snap = twin.round_snapshot
    if snap is None:
        raise BranchError("no decision is pending to fork from (the twin keeps no round snapshot)")
    branch = twin.branch_twin(snap)
    results = []
    for alt in alternatives:
        branch.restore(snap)
        branch.forced[snap.round + 1] = _forced(alt)
        results.append(roll(branch, snap, horizon_s))
    return results


def _forced(alt):
    from twin.core.master import Forced

    return Forced(tuple(alt), merge=False)


def roll(branch, snap, horizon_s: float | None) -> dict[str, Any]:
    """Run ``branch`` (just restored to ``snap``) to the end or for ``horizon_s``; its KPIs from the fork on."""
    from twin.core.master import PAUSED

    stops0, stop_steps0 = branch.monitor.stops, branch.monitor.time_in_stop_steps
    viol0, done0 = len(branch.metrics.violations), len(branch.state.done)
    if horizon_s is not None:
        branch.pause_at_step = snap.n + max(1, int(math.ceil(horizon_s / branch.h - 1e-9)))
    branch._begin()
    reason = None
    while reason is None:
        reason = branch._tick()
    t_end = branch.n * branch.h
    finished = reason == "finished"
    to_go = (branch.state.makespan if finished else t_end) - snap.t_s
    if reason is PAUSED:
        to_go += branch.remaining_estimate()
    return {"makespan_to_go_s": round(to_go, 6), "finished": finished,
            "end": "horizon" if reason is PAUSED else reason,
            "protective_stops": branch.monitor.stops - stops0,
            "time_in_stop_s": round((branch.monitor.time_in_stop_steps - stop_steps0) * branch.h, 6),
            "violations": len(branch.metrics.violations) - viol0,
            "tasks_done": len(branch.state.done) - done0}
