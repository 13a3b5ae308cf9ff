"""KPIs of a co-simulated run, accumulated step by step and written to ``summary.json``.

The keys of ``twin plan --json`` (``scenario``, ``planner``, ``seed``,
``makespan_s``, ``safety_index``, ``assignments``, ``rounds``,
``violations``) come first, so a twin run and an evaluator run compare key
by key; the twin adds what only a co-simulation can measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from planner.rules import count_by_kind


@dataclass
class RunMetrics:
    scenario: str
    planner: str
    predictor: str
    seed: int
    h: float
    assignments: list[dict[str, Any]] = field(default_factory=list)
    rounds: list[dict[str, Any]] = field(default_factory=list)
    violations: list[dict[str, Any]] = field(default_factory=list)
    unsafe_assignments: int = 0
    sr_over_d_sum: float = 0.0
    steps: int = 0
    min_separation: float = math.inf  # whole body to whole robot, surface to surface
    min_separation_pair: tuple[str, str] | None = None
    min_separation_hand: float = math.inf  # hand point to tool tip (the check before the body)
    interpenetration_steps: int = 0  # the robot's point at the pair moving (above standstill) inside the body
    contact_steps: int = 0  # robot moving within touching distance of the body
    idle_steps: dict[str, int] = field(default_factory=lambda: {"human": 0, "robot": 0})
    hand_path: float = 0.0
    prediction_error: list[dict[str, Any]] = field(default_factory=list)
    can_frames: int = 0
    can_errors: int = 0

    def _separations(self, status, hand_sep: float, k: int, robot_moving: bool) -> None:
        d = status.separation
        if d < self.min_separation:
            self.min_separation = d
            self.min_separation_pair = (status.human_part, status.robot_link)
        self.min_separation_hand = min(self.min_separation_hand, hand_sep)
        if robot_moving and d < 0.0:
            self.interpenetration_steps += k
        if status.contact is not None:
            self.contact_steps += k

    def step(self, status, hand_sep: float, safety_range: float, idle: dict[str, bool], hand_moved: float,
             robot_moving: bool) -> None:
        """One macro step: ``status`` the monitor's (whole-body separation, pair), ``hand_sep`` hand to tool."""
        self.steps += 1
        # 001 Eq. (12): S = (1/T) sum_t SR_t / D_t, each term weighted by the macro step; D is 001's distance
        # between the hand and the end effector, so S stays the paper's figure.
        self.sr_over_d_sum += safety_range / max(hand_sep, 1e-3)
        self._separations(status, hand_sep, 1, robot_moving)
        for w, is_idle in idle.items():
            if is_idle:
                self.idle_steps[w] += 1
        self.hand_path += hand_moved

    def step_many(self, k: int, status, hand_sep: float, safety_range: float, idle: dict[str, bool]) -> None:
        """``k`` macro steps of a cell where nothing moves (the event-driven master's skipped steps)."""
        self.steps += k
        self.sr_over_d_sum += k * (safety_range / max(hand_sep, 1e-3))
        self._separations(status, hand_sep, k, False)
        for w, is_idle in idle.items():
            if is_idle:
                self.idle_steps[w] += k

    def summary(self, *, makespan: float, protective_stops: int, time_in_stop_s: float, wall_s: float,
                interrupted: bool, finished: bool, reason: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        sim_t = self.steps * self.h
        return {
            "scenario": self.scenario,
            "planner": self.planner,
            "predictor": self.predictor,
            "seed": self.seed,
            "makespan_s": round(makespan, 6),
            "safety_index": round(self.sr_over_d_sum / self.steps, 6) if self.steps else 0.0,
            "assignments": self.assignments,
            "rounds": self.rounds,
            "violations": self.violations,
            "violation_counts": count_by_kind(self.violations),
            "min_separation_m": round(self.min_separation, 6) if math.isfinite(self.min_separation) else None,
            "min_separation_pair": list(self.min_separation_pair) if self.min_separation_pair else None,
            "min_separation_hand_m": (round(self.min_separation_hand, 6) if math.isfinite(self.min_separation_hand)
                                      else None),
            "interpenetration_s": round(self.interpenetration_steps * self.h, 6),
            "contact_s": round(self.contact_steps * self.h, 6),
            "protective_stops": protective_stops,
            "time_in_stop_s": round(time_in_stop_s, 6),
            "unsafe_assignments": self.unsafe_assignments,
            "idle_time_s": {w: round(n * self.h, 6) for w, n in self.idle_steps.items()},
            "hand_path_length_m": round(self.hand_path, 6),
            "prediction_error_m": self.prediction_error,
            "planner_latency_ms": [r["latency_ms"] for r in self.rounds],
            "tasks_done": sum(1 for a in self.assignments if a["outcome"] == "done"),
            "tasks_failed": sum(1 for a in self.assignments if a["outcome"] != "done"),
            "can_frames": self.can_frames,
            "can_errors": self.can_errors,
            "sim_time_s": round(sim_t, 6),
            "wall_s": round(wall_s, 6),
            "rtf": round(sim_t / wall_s, 3) if wall_s > 0 else None,
            "finished": finished,
            "interrupted": interrupted,
            "end_reason": reason,
            **(extra or {}),
        }


# Keys whose values depend on the wall clock; excluded when comparing runs for determinism.
WALL_CLOCK_KEYS = ("wall_s", "rtf", "planner_latency_ms", "setup_s")


def deterministic_view(summary: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in summary.items() if k not in WALL_CLOCK_KEYS}
    out["rounds"] = [{k: v for k, v in r.items() if k != "latency_ms"} for r in summary.get("rounds", [])]
    return out
