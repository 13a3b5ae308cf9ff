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
    min_separation: float = math.inf
    idle_steps: dict[str, int] = field(default_factory=lambda: {"human": 0, "robot": 0})
    hand_path: float = 0.0
    prediction_error: list[dict[str, Any]] = field(default_factory=list)
    can_frames: int = 0
    can_errors: int = 0

    def step(self, separation: float, safety_range: float, idle: dict[str, bool], hand_moved: float) -> None:
        self.steps += 1
        # 001 Eq. (12): S = (1/T) sum_t SR_t / D_t, each term weighted by the macro step.
        self.sr_over_d_sum += safety_range / max(separation, 1e-3)
        self.min_separation = min(self.min_separation, separation)
        for w, is_idle in idle.items():
            if is_idle:
                self.idle_steps[w] += 1
        self.hand_path += hand_moved

    def step_many(self, k: int, separation: float, safety_range: float, idle: dict[str, bool]) -> None:
        """``k`` macro steps of a cell where nothing moves (the event-driven master's skipped steps)."""
        self.steps += k
        self.sr_over_d_sum += k * (safety_range / max(separation, 1e-3))
        self.min_separation = min(self.min_separation, separation)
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
