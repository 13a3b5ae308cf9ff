"""Liveness of a co-simulated run: a progress watchdog and the operator's step-aside geometry.

A run makes **progress** while a task starts or ends, or a worker (hand or
tool) moves more than ``move_tol_m`` (1 cm) from where it was when progress
was last seen. :class:`ProgressWatchdog` reports a **stall** when nothing of
the kind happened for ``timeout_s`` simulated seconds (default 30 s).

The orchestrator then resolves what it can, in this order (:class:`StallLadder`):

1. **step aside** -- an idle operator near the robot's way is sent to a point
   clear of the whole path from the tool's *actual* position to its task
   point, by the stop distance in force plus the monitor's margins
   (:func:`aside_point`); each further stall tries another direction;
2. **re-plan** -- a round is forced with the stalled pairing excluded;
3. **deadlock** -- the run ends with ``end_reason`` "deadlock", an event
   naming who blocks whom and why, and ``finished: false``.

Nothing here imports the simulator: the geometry is plain arithmetic on
positions, so it is tested on its own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

Vec3 = tuple[float, float, float]

DEFAULT_TIMEOUT_S = 30.0
MOVE_TOL_M = 0.01
# The human FMU's default workspace (fmus/human_motion/model.c: ws_min / ws_max): targets are clamped to it.
FMU_WORKSPACE = ((-0.30, -0.90, 0.0), (1.30, 0.90, 1.0))
# Directions tried for a step-aside, as angle offsets (degrees) from "straight away from the robot's path".
_OFFSETS = (0.0, 45.0, -45.0, 90.0, -90.0, 135.0, -135.0, 180.0)


class ProgressWatchdog:
    """Reports a stall after ``timeout_s`` simulated seconds without progress (see the module docstring)."""

    def __init__(self, timeout_s: float = DEFAULT_TIMEOUT_S, move_tol_m: float = MOVE_TOL_M):
        if not timeout_s > 0:
            raise ValueError(f"watchdog timeout must be > 0 s, got {timeout_s}")
        self.timeout_s = float(timeout_s)
        self.move_tol_m = float(move_tol_m)
        self._t0 = 0.0
        self._anchor: tuple[Vec3, Vec3] | None = None

    def reset(self, t: float, hand: Sequence[float], tool: Sequence[float]) -> None:
        """Progress seen at ``t``: the clock restarts and the positions become the new anchor."""
        self._t0 = t
        self._anchor = (tuple(hand), tuple(tool))  # type: ignore[assignment]

    def step(self, t: float, hand: Sequence[float], tool: Sequence[float], task_event: bool) -> bool:
        """One macro step; True when the run has stalled (then call :meth:`reset` after acting)."""
        if self._anchor is None or task_event:
            self.reset(t, hand, tool)
            return False
        h0, r0 = self._anchor
        if math.dist(hand, h0) > self.move_tol_m or math.dist(tool, r0) > self.move_tol_m:
            self.reset(t, hand, tool)
            return False
        return t - self._t0 >= self.timeout_s - 1e-9

    @property
    def since(self) -> float:
        """Simulated time of the last progress."""
        return self._t0


def distance_to_segment(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    """Distance from ``p`` to the segment ``a``-``b`` (3-D)."""
    ab = [b[i] - a[i] for i in range(3)]
    ap = [p[i] - a[i] for i in range(3)]
    den = sum(c * c for c in ab)
    s = 0.0 if den < 1e-18 else max(0.0, min(1.0, sum(ap[i] * ab[i] for i in range(3)) / den))
    return math.dist(p, [a[i] + s * ab[i] for i in range(3)])


def _closest_on_segment(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> list[float]:
    ab = [b[i] - a[i] for i in range(3)]
    den = sum(c * c for c in ab)
    s = 0.0 if den < 1e-18 else max(0.0, min(1.0, sum((p[i] - a[i]) * ab[i] for i in range(3)) / den))
    return [a[i] + s * ab[i] for i in range(3)]


def aside_point(hand: Sequence[float], tool: Sequence[float], target: Sequence[float], clear: float,
                attempt: int = 0, *, fallback: Sequence[float] | None = None,
                workspace: tuple[Vec3, Vec3] = FMU_WORKSPACE) -> Vec3 | None:
    """Where an idle operator steps to so the robot can pass: a point at least ``clear`` (the stop
    distance in force plus margins) from the whole path ``tool`` -> ``target`` in the table plane.

    Candidate directions fan out from "straight away from the nearest point of the path"; each is
    walked out until it is clear (inside the FMU's workspace, where targets are clamped). The clear
    candidates are ranked by how far the hand must travel and ``attempt`` picks the next one, so a
    retry goes in another direction. ``fallback`` (e.g. the operator's start) gives the direction when
    the hand is right on the path. None when no direction is clear.
    """
    lo, hi = workspace
    near = _closest_on_segment(hand, tool, target)
    dx, dy = hand[0] - near[0], hand[1] - near[1]
    norm = math.hypot(dx, dy)
    if norm < 1e-6:
        ref = fallback if fallback is not None else (near[0] + 1.0, near[1], near[2])
        dx, dy = ref[0] - near[0], ref[1] - near[1]
        norm = math.hypot(dx, dy) or 1.0
    base = math.atan2(dy, dx)
    z = max(float(hand[2]), float(target[2]), float(tool[2]))
    found: list[tuple[float, int, Vec3]] = []
    for k, off in enumerate(_OFFSETS):
        a = base + math.radians(off)
        ux, uy = math.cos(a), math.sin(a)
        for step in range(1, 41):  # up to 1 m, 2.5 cm at a time
            s = 0.025 * step
            p = (min(max(hand[0] + s * ux, lo[0]), hi[0]), min(max(hand[1] + s * uy, lo[1]), hi[1]),
                 min(max(z, lo[2]), hi[2]))
            if distance_to_segment(p, tool, target) >= clear and math.dist(p[:2], tool[:2]) >= clear:
                # Walked out in 2.5 cm steps, two directions often tie on the distance: rounded to the
                # nanometre, the tie goes to the fan's order, not to the last bits of the hand position.
                found.append((round(math.dist(p, hand), 9), k, p))
                break
    if not found:
        return None
    found.sort()
    return found[attempt % len(found)][2]


@dataclass
class StallLadder:
    """What the orchestrator has tried for the current stall: step-asides, then re-plans, then deadlock."""

    max_asides: int = 4
    max_replans: int = 1
    asides: int = 0
    replans: int = 0

    def clear(self) -> None:
        self.asides = 0
        self.replans = 0

    def next_action(self, can_step_aside: bool, can_replan: bool) -> str:
        """``"aside"``, ``"replan"`` or ``"deadlock"``; counts the action it returns."""
        if can_step_aside and self.asides < self.max_asides:
            self.asides += 1
            return "aside"
        if can_replan and self.replans < self.max_replans:
            self.replans += 1
            return "replan"
        return "deadlock"
