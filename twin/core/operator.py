"""The scenario's ``[human]`` table: who stands at the table, where, and how they move.

Every key is optional; the defaults fit every shipped scenario::

    [human]
    stance = [1.15, 0.0]     # m, world x, y of the point between the feet (default: behind the table edge
                             #    opposite the robot, in line with human_start)
    facing = 180.0           # deg, the direction the operator faces (default: square to that edge, inward)
    stature = 1.75           # m (or percentile + population instead)
    percentile = 50          # 1..99, with population = "male" | "female" (ANSUR II, Gordon et al. 2014)
    handedness = "right"     # which hand works
    reach = "fitts"          # reaches: Fitts-type duration with minimum-jerk profiles; "paper": every move
                             #    at the cell's hand_speed (001 Table 6)
    peak_speed = 1.5         # m/s, cap on the hand's peak speed in a reach (ISO 13855 assumes 2.0 m/s)
    approach_speed = "measured"   # SSM's v_h: the closest part's measured speed toward the robot (with the
                             #    monitor's floor), or "iso13855": 2.0 m/s for arm parts, 1.6 m/s for the body
    track = "shadow.csv"     # a recorded body track (CSV or BVH) drives the body instead of the FMU

Which motion each speed governs: the cell's ``hand_speed`` (001 Table 6, 10 cm/s, "the hand of the human for
disassembly") governs the planners' travel times and the twin's short stand-by drift after a task; the reaches
to a task, step-asides and retreats follow the Fitts-type law (``reach = "fitts"``) capped by ``peak_speed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist
from typing import Any

from planner.domain import CellSpec

# ANSUR II (Gordon et al. 2014, the 2012 US Army anthropometric survey): stature mean and standard deviation, m.
STATURE_BY_POPULATION = {"male": (1.7558, 0.0686), "female": (1.6285, 0.0640)}
STATURE_RANGE = (1.40, 2.10)  # the human FMU's stature range
# How far behind the table edge the operator's feet stand (m): the pelvis just clear of the edge.
STANCE_BEHIND_EDGE = 0.15
# The floor below the table top (m): twin.core.cell.scene.TABLE_HEIGHT.
FLOOR_BELOW_TOP = 0.75
FITTS_A, FITTS_B, FITTS_W = 0.10, 0.12, 0.02
DEFAULT_PEAK_SPEED = 1.5

FIELDS = ("stance", "facing", "stature", "percentile", "population", "handedness", "reach", "peak_speed",
          "approach_speed", "track")


@dataclass(frozen=True)
class HumanSpec:
    """The operator, resolved: every value a number (``facing`` in radians)."""

    stance: tuple[float, float]
    facing: float
    stature: float
    handedness: str = "right"
    reach: str = "fitts"
    peak_speed: float = DEFAULT_PEAK_SPEED
    approach_speed: str = "measured"
    track: Path | None = None

    @property
    def handedness_index(self) -> int:
        return 1 if self.handedness == "left" else 0

    def fmu_parameters(self, cell: CellSpec) -> dict[str, float | int]:
        """The human FMU's body parameters for this operator (fmus/README.md)."""
        return {"stance_x": self.stance[0], "stance_y": self.stance[1], "facing": self.facing,
                "floor_z": cell.table_center[2] - FLOOR_BELOW_TOP, "stature": self.stature,
                "handedness": self.handedness_index, "reach_model": 1 if self.reach == "fitts" else 0,
                "peak_speed": self.peak_speed, "fitts_a": FITTS_A, "fitts_b": FITTS_B, "fitts_w": FITTS_W}


def default_stance(cell: CellSpec) -> tuple[tuple[float, float], float]:
    """Feet behind the table edge opposite the robot base, in line with the hand's start along that edge, facing
    square to the edge, inward: ((x, y), facing in radians)."""
    cx, cy, _ = cell.table_center
    sx, sy = cell.table_size
    bx, by, _ = cell.robot_base
    hx, hy, _ = cell.human_start
    # The edge whose outward normal points most away from the robot base.
    dx, dy = cx - bx, cy - by
    if abs(dx) / sx >= abs(dy) / sy:
        sign = 1.0 if dx >= 0 else -1.0
        x = cx + sign * (sx / 2 + STANCE_BEHIND_EDGE)
        y = min(max(hy, cy - sy / 2), cy + sy / 2)
        return (x, y), math.pi if sign > 0 else 0.0
    sign = 1.0 if dy >= 0 else -1.0
    y = cy + sign * (sy / 2 + STANCE_BEHIND_EDGE)
    x = min(max(hx, cx - sx / 2), cx + sx / 2)
    return (x, y), -math.pi / 2 if sign > 0 else math.pi / 2


def resolve(raw: Any, cell: CellSpec, base_dir: Path | None, bad) -> HumanSpec:
    """The ``[human]`` table checked (``bad(where, field, msg)`` for each problem) and resolved with defaults."""
    stance, facing = default_stance(cell)
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        bad("human", "human", "expected a table")
        raw = {}
    for key in raw:
        if key not in FIELDS:
            bad("human", key, f"unknown key (expected one of {', '.join(FIELDS)})")
    stature = 1.75
    kw: dict[str, Any] = {}

    def number(key: str, lo: float, hi: float, unit: str) -> float | None:
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            bad("human", key, f"expected a number ({unit}), got {v!r}")
            return None
        if not lo <= v <= hi:
            bad("human", key, f"must lie in [{lo:g}, {hi:g}] {unit}, got {v!r}")
            return None
        return float(v)

    if "stance" in raw:
        v = raw["stance"]
        if (not isinstance(v, list) or len(v) != 2
                or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
            bad("human", "stance", f"expected [x, y] in metres, got {v!r}")
        elif not all(-10 <= x <= 10 for x in v):
            bad("human", "stance", f"must lie in [-10, 10] m, got {v!r}")
        else:
            stance = (float(v[0]), float(v[1]))
    if "facing" in raw and (f := number("facing", -360.0, 360.0, "deg")) is not None:
        facing = math.radians(f)
    if "stature" in raw and "percentile" in raw:
        bad("human", "percentile", "give stature or percentile, not both")
    elif "stature" in raw:
        if (v := number("stature", *STATURE_RANGE, "m")) is not None:
            stature = v
    elif "percentile" in raw:
        population = raw.get("population", "male")
        if population not in STATURE_BY_POPULATION:
            bad("human", "population", f"expected one of {', '.join(STATURE_BY_POPULATION)}, got {population!r}")
        elif (p := number("percentile", 1.0, 99.0, "%")) is not None:
            mean, sd = STATURE_BY_POPULATION[population]
            stature = mean + sd * NormalDist().inv_cdf(p / 100.0)
    if "population" in raw and "percentile" not in raw:
        bad("human", "population", "only with percentile")
    for key, choices in (("handedness", ("right", "left")), ("reach", ("fitts", "paper")),
                         ("approach_speed", ("measured", "iso13855"))):
        if key in raw:
            if raw[key] not in choices:
                bad("human", key, f"expected one of {', '.join(choices)}, got {raw[key]!r}")
            else:
                kw[key] = raw[key]
    if "peak_speed" in raw and (v := number("peak_speed", 0.05, 5.0, "m/s")) is not None:
        kw["peak_speed"] = v
    if "track" in raw:
        v = raw["track"]
        if not isinstance(v, str) or not v:
            bad("human", "track", f"expected a file name (CSV or BVH), got {v!r}")
        else:
            path = Path(v) if Path(v).is_absolute() or base_dir is None else base_dir / v
            if path.suffix.lower() not in (".csv", ".bvh"):
                bad("human", "track", f"{v}: expected a .csv or .bvh file")
            elif not path.is_file():
                bad("human", "track", f"{v}: no such file")
            else:
                kw["track"] = path
    return HumanSpec(stance=stance, facing=facing, stature=stature, **kw)
