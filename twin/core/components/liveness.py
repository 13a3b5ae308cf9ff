"""Liveness of a co-simulated run: a progress watchdog and the operator's step-aside geometry.

A run makes **progress** while a task starts or ends, or a worker (hand or
tool) moves more than ``move_tol_m`` (1 cm) from where it was when progress
was last seen. :class:`ProgressWatchdog` reports a **stall** when nothing of
the kind happened for ``timeout_s`` simulated seconds (default 30 s).

The orchestrator then resolves what it can, in this order (:class:`StallLadder`):

1. **step aside** -- an idle operator whose body is near the robot's way is
   sent to a point where the whole body -- trunk, shoulders, head and both
   arms, as the human model poses it for that hand point -- is clear of the
   robot's swept path (its bounding capsules at the configurations it still
   passes through on its way to the task and back) by the stop distance in
   force plus the monitor's margins, which the operator can reach from the
   stance and which keeps every body point out of the robot's base column
   (:func:`body_aside_point`); each further stall tries another point;
2. **re-plan** -- a round is forced with the stalled pairing excluded;
3. **deadlock** -- the run ends with ``end_reason`` "deadlock", an event
   naming who blocks whom and why, and ``finished: false``.

The geometry imports no simulator: plain arithmetic on positions and
capsules (numpy), so it is tested on its own.

The ``liveness`` component below puts these parts to work: the twin never hangs silently.

After each executed step the progress watchdog looks at the hand, the tool and the task events. An
idle operator standing in the robot's way is sent aside at once; a stall climbs the ladder: step aside
in another direction, re-plan without the stalled pairing, then end the run "deadlock" naming who
blocks whom. Its ``quiet_until`` is the watchdog's deadline: the step where a stall would be seen is
an ordinary one, never skipped over.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner import rules
from twin.core import events as ev
from twin.core.components.clock import first_step_reaching
from twin.core.context import run_state

Vec3 = tuple[float, float, float]

DEFAULT_TIMEOUT_S = 30.0
MOVE_TOL_M = 0.01
# The human FMU's default workspace (fmus/human_motion/model.c: ws_min / ws_max): targets are clamped to it.
FMU_WORKSPACE = ((-0.30, -0.90, 0.0), (1.30, 0.90, 1.0))
# Directions tried for a step-aside, as angle offsets (degrees) from "straight away from the robot's path".
_OFFSETS = (0.0, 45.0, -45.0, 90.0, -90.0, 135.0, -135.0, 180.0)


@run_state("_t0", "_anchor")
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


def segment_distances(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distances between segments ``p0``-``p1`` and ``q0``-``q1`` (arrays of points (..., 3), broadcast), by
    the clamped closest-point parameters of the two lines (Ericson, Real-Time Collision Detection, 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    denom = a * e - b * b
    small_a, small_e = a < 1e-18, e < 1e-18
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-18, np.clip((b * f - c * e) / np.where(denom > 1e-18, denom, 1.0), 0.0, 1.0), 0.0)
        t = np.where(small_e, 0.0, (b * s + f) / np.where(small_e, 1.0, e))
        # t outside [0, 1]: clamp it and recompute s for the clamped t.
        s = np.where(t < 0.0, np.clip(-c / np.where(small_a, 1.0, a), 0.0, 1.0), s)
        s = np.where(t > 1.0, np.clip((b - c) / np.where(small_a, 1.0, a), 0.0, 1.0), s)
        t = np.clip(t, 0.0, 1.0)
        # A degenerate first segment is a point.
        s = np.where(small_a, 0.0, s)
        t = np.where(small_a & ~small_e, np.clip(f / np.where(small_e, 1.0, e), 0.0, 1.0), t)
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    return np.linalg.norm(cp - cq, axis=-1)


def capsule_clearance(ha: np.ndarray, hb: np.ndarray, hr: np.ndarray, ra: np.ndarray, rb: np.ndarray,
                      rr: np.ndarray) -> tuple[float, int, int]:
    """Smallest surface distance between body capsules (``ha``, ``hb``: (n, 3), radii ``hr``) and robot capsules
    (``ra``, ``rb``: (m, 3), radii ``rr``), with the indices of the pair."""
    d = segment_distances(ha[:, None, :], hb[:, None, :], ra[None, :, :], rb[None, :, :]) - hr[:, None] - rr[None, :]
    k = int(np.argmin(d))
    i, j = divmod(k, d.shape[1])
    return float(d[i, j]), i, j


@dataclass(frozen=True)
class SweptPath:
    """The robot's bounding capsules at the configurations it still passes through: ends (m, 3), radii (m,)."""

    a: np.ndarray
    b: np.ndarray
    r: np.ndarray
    links: tuple[str, ...]

    @classmethod
    def from_samples(cls, a: np.ndarray, b: np.ndarray, r: np.ndarray, links: Sequence[str]) -> SweptPath:
        """From (K, 9, 3) ends at K configurations and the 9 radii."""
        k = a.shape[0]
        return cls(a.reshape(-1, 3), b.reshape(-1, 3), np.tile(r, k), tuple(links) * k)

    def clearance(self, body: np.ndarray, radii: np.ndarray) -> tuple[float, int, int]:
        """The body's ((12, >=3) points, capsule radii) smallest surface distance to the path, and the pair."""
        from twin.core import body as bodymod

        return capsule_clearance(body[bodymod.CAPSULE_A, :3], body[bodymod.CAPSULE_B, :3], radii, self.a, self.b,
                                 self.r)


def body_aside_point(hand: Sequence[float], stance: Sequence[float], facing: float, path: SweptPath,
                     clear: float, attempt: int, body_at, radii: np.ndarray, *, base: Sequence[float],
                     base_column: float, table_top: float, clear_hand: float | None = None,
                     workspace: tuple[Vec3, Vec3] = FMU_WORKSPACE) -> tuple[Vec3, float] | None:
    """Where an idle operator puts the working hand so that the whole body is clear of the robot's swept path.

    Candidates lie on the operator's own side of the table: a grid of hand points in front of the stance
    (0.2-0.6 m forward, up to 1 m to either side -- beyond arm's reach the operator steps along the edge --,
    0.1 and 0.25 m above the table top), nearest to the hand first. A candidate is taken when the hand's
    point is ``clear_hand`` (default ``clear``; the hand's safety range) clear of the path, ``body_at(p)``
    -- the body as the human model poses it with the hand at ``p``: ``(points (12, >=3), reachable)``, or
    ``None`` when it cannot tell (then the hand's point alone decides) -- is reachable, no body point lies within ``base_column`` (m, horizontally)
    of the robot's base axis, and every body capsule is ``clear`` (surface to surface) of every capsule on the
    path. The clear candidates are ranked by how far the hand travels, and ``attempt`` picks the next one on a
    retry. Returns ``(point, clearance)`` or None when no candidate is clear.
    """
    lo, hi = workspace
    f = (math.cos(facing), math.sin(facing))
    lat = (-f[1], f[0])
    cands = []
    clear_hand = clear if clear_hand is None else clear_hand
    for fwd in (0.2, 0.3, 0.4, 0.5, 0.6):
        for side in np.linspace(-1.0, 1.0, 21):
            for up in (0.10, 0.25):
                x = stance[0] + fwd * f[0] + side * lat[0]
                y = stance[1] + fwd * f[1] + side * lat[1]
                p = (min(max(x, lo[0]), hi[0]), min(max(y, lo[1]), hi[1]), min(max(table_top + up, lo[2]), hi[2]))
                cands.append((round(math.dist(p, hand), 9), p))
    cands.sort()
    found: list[tuple[Vec3, float]] = []
    hp = np.zeros((1, 3))
    for _, p in cands:
        hp[0] = p
        if math.hypot(p[0] - base[0], p[1] - base[1]) < base_column:
            continue
        near = float((segment_distances(hp, hp, path.a, path.b) - path.r).min())
        if near < clear_hand:
            continue
        posed = body_at(p)
        if posed is None:  # a human that cannot be asked how it would stand is judged by its hand's point
            found.append((p, near))
            if len(found) > attempt:
                break
            continue
        points, reachable = posed
        if not reachable:
            continue
        if float(np.hypot(points[:, 0] - base[0], points[:, 1] - base[1]).min()) < base_column:
            continue
        gap = path.clearance(points, radii)[0]
        if gap >= clear:
            found.append((p, gap))
            if len(found) > attempt:
                break
    if not found:
        return None
    return found[attempt % len(found)]


@run_state("asides", "replans")
class StallLadder:
    """What the orchestrator has tried for the current stall: step-asides, then re-plans, then deadlock."""

    def __init__(self, max_asides: int = 4, max_replans: int = 1) -> None:
        self.max_asides = max_asides
        self.max_replans = max_replans
        self.asides = 0
        self.replans = 0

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


@run_state("aside_for", "aside_attempt", "deadlock", "_swept", "_checked")
class Liveness:
    def __init__(self, product, radii, *, timeout_s: float, planner_id: str, h: float,
                 emit: Callable[[float, ev.Record], None], facing: float = 3.141592653589793):
        self.h = h
        self.product = product
        self.radii = radii  # the body capsules' radii (m, twin.core.body.CAPSULES order), from the anthropometry
        self.planner_id = planner_id
        self.emit = emit
        self.watchdog = ProgressWatchdog(timeout_s)
        self.ladder = StallLadder()
        self.aside_for: tuple[str, int] | None = None
        self.aside_attempt = 0
        self.deadlock: dict[str, str] | None = None
        self.facing = facing  # where the operator faces (rad): step-aside points lie on that side
        self._swept: tuple | None = None
        self._checked: tuple | None = None
        self.u = self.send = None  # wired by the diagram (bind)

    def bind(self, u, send) -> None:
        self.u, self.send = u, send

    def quiet_until(self) -> float | None:
        """The watchdog's deadline (the master keeps the step that sees it an ordinary one), or ``None``
        when a step-aside is due now."""
        if self.aside_target() is not None:
            return None
        return self.watchdog.since + self.watchdog.timeout_s - 1e-6

    def next_step(self, n: int) -> int:
        """``n`` while a step-aside is due; else the step before the one that sees the watchdog's deadline
        (the step where a stall would be seen is an ordinary one, never skipped into)."""
        until = self.quiet_until()
        return n if until is None else first_step_reaching(until, n, self.h) - 1

    def after_step(self, t1: float) -> None:
        u = self.u
        event = u.tasks().task_event
        if self.watchdog.step(t1, u.hand(), tuple(float(x) for x in u.tcp_sample()), event):
            status = u.status()
            self.on_stall(t1, status.separation, status)
        elif event:
            self.ladder.clear()
            self.send.progress()

    def after_skip(self, t1: float) -> None:
        """Nothing moves in a skipped stretch: the watchdog sees its first step (it may re-anchor there,
        as in lock-step); its deadline lies beyond the last (``quiet_until``)."""
        self.watchdog.step(t1, self.u.hand(), tuple(float(x) for x in self.u.tcp_sample()), False)

    # -- step aside ---------------------------------------------------------------------------
    # Horizontal radius of the robot's base column (m): the shoulder's bounding capsule turning about the base
    # axis; no body point is sent inside it.
    BASE_COLUMN = 0.25

    def swept_path(self, task_id: str, fresh: bool = False) -> SweptPath:
        """The robot's capsules along what is left of its way to the task and back (cached per task)."""
        if fresh or self._swept is None or self._swept[0] != task_id:
            from twin.core.cell.proximity import robot_capsules

            a, b, r = self.u.path_left()
            self._swept = (task_id, SweptPath.from_samples(a, b, r, [c.link for c in robot_capsules()]))
        return self._swept[1]

    def aside_target(self, attempt: int | None = None):
        """``(aside, k, clear, tool)`` for a step-aside the operator should make now, else None (no side effect)."""
        u = self.u
        s = u.tasks()
        a = s.active["robot"]
        if a is None or s.active["human"] is not None:
            return None
        if attempt is None and self.aside_for is not None and self.aside_for[0] == a.task.id:
            return None
        clear, clear_hand = u.clearances()
        radii = self.radii
        body, hand_point = u.body(), u.hand()
        if attempt is None:
            key = (a.task.id, u.body_version())
            if key == self._checked:
                return None  # the body has not moved since it was found clear of this task's path
            self._checked = key
            path = self.swept_path(a.task.id)
            hand = np.asarray(hand_point, dtype=float)[None, :]
            near_hand = float((segment_distances(hand, hand, path.a, path.b) - path.r).min())
            if path.clearance(body, radii)[0] >= clear and near_hand >= clear_hand:
                return None
        path = self.swept_path(a.task.id, fresh=attempt is not None)
        k = self.aside_attempt if attempt is None else attempt
        cell = self.product.cell
        pelvis = body[0]
        found = body_aside_point(hand_point, (float(pelvis[0]), float(pelvis[1])), self.facing, path, clear * 1.05,
                                    k, u.pose_probe(), radii, base=cell.robot_base, base_column=self.BASE_COLUMN,
                                    table_top=cell.table_center[2], clear_hand=clear_hand * 1.05)
        if found is None:
            return None
        tool = tuple(float(x) for x in u.tcp())
        return found[0], k, clear, tool

    def clear_the_way(self, t: float, *, attempt: int | None = None) -> bool:
        """An idle operator standing in the robot's way steps aside (FMU command 3).

        The SSM monitor would otherwise hold the robot for as long as the operator
        rests there -- forever, on a product as small as the HDD where every
        stand-by point lies within the safety range of some task. The way is the
        whole path from the tool's *actual* position to its task point; the
        operator goes to a point clear of it by the stop distance in force plus
        the monitor's margins (twin.core.components.liveness.aside_point). ``attempt`` (from the
        watchdog, after a stall) asks for another direction. True when sent.
        """
        target = self.aside_target(attempt)
        if target is None:
            return False
        aside, k, clear, tool = target
        a = self.u.tasks().active["robot"]
        self.send.aside(aside, t)  # the FMU reaches t with its old inputs first
        self.aside_for = (a.task.id, k)
        self.emit(t, ev.Message(
            f"operator steps aside to ({aside[0]:.3f}, {aside[1]:.3f}) to clear task {a.task.id} for the robot "
            f"(tool at ({tool[0]:.3f}, {tool[1]:.3f}), clearance {clear:.3f} m)"))
        return True

    # -- stalls -------------------------------------------------------------------------------
    def on_stall(self, t: float, sep: float, status) -> None:
        """The watchdog saw no progress: step aside, then re-plan without the stalled pairing, then end."""
        s = self.u.tasks()
        robot, human = s.active["robot"], s.active["human"]
        can_aside = robot is not None and human is None
        can_replan = bool(s.free_workers()) and bool(s.remaining)
        action = self.ladder.next_action(can_aside, can_replan)
        self.watchdog.reset(t, self.u.hand(), tuple(float(x) for x in self.u.tcp()))
        if action == "aside":
            self.aside_attempt += 1
            if self.clear_the_way(t, attempt=self.aside_attempt):
                return
            action = self.ladder.next_action(False, can_replan)
        if action == "replan":
            excluded = {(v.task, v.worker) for v in s.last_refused if v.task and v.worker}
            self.send.replan(excluded)
            without = " without " + ", ".join(f"{a}->{b}" for a, b in sorted(excluded)) if excluded else ""
            self.emit(t, ev.Message(f"no progress for {self.watchdog.timeout_s:.0f} s: re-plan{without}"))
            return
        blocker, blocked, why = self.who_blocks(sep, status)
        parts = ((status.human_part, status.robot_link) if s.active["robot"] is not None and status.stopped
                 else (None, None))
        self.emit(t, ev.Deadlock(blocker, blocked, why, round(t - self.watchdog.timeout_s, 6), *parts))
        self.deadlock = {"blocker": blocker, "blocked": blocked, "reason": why}
        if parts[0] is not None:
            self.deadlock.update(human_part=parts[0], robot_link=parts[1])
        self.send.deadlock()

    def who_blocks(self, sep: float, status) -> tuple[str, str, str]:
        s = self.u.tasks()
        robot, human = s.active["robot"], s.active["human"]
        if robot is not None and status.stopped:
            who = "human" if human is None else f"human (on {human.task.id})"
            return who, f"robot (on {robot.task.id})", (
                f"protective stop: the operator's {status.human_part} is {sep:.3f} m from the robot's "
                f"{status.robot_link}, stop distance {status.stop_distance:.3f} m (hand to robot "
                f"{status.hand_separation:.3f} m)")
        left = sorted(set(s.remaining) - set(rules.blocked_closure(self.product, s.cap.tasks, s.done)))
        if s.vetoes_since_event:
            vetoes = ", ".join(f"{tk}->{w} {k} time{'s' if k > 1 else ''}"
                               for (tk, w), k in sorted(s.vetoes_since_event.items()))
            return "supervisor", ", ".join(s.free_workers()) or "cell", (
                f"every pairing left for tasks {', '.join(left)} was vetoed since the last task ended ({vetoes})")
        refused = "; ".join(f"{v.task}->{v.worker}: {v.kind.value}" for v in s.last_refused)
        return "planner " + self.planner_id, ", ".join(s.free_workers()) or "cell", (
            f"no admissible assignment for tasks {', '.join(left)}" + (f" (refused: {refused})" if refused else ""))
