"""Declared planner configuration keys: name, type, range, default.

Each built-in planner class lists its keys in ``config_keys``; :data:`COMMON` (seed, predictor) are
accepted by every planner. ``check_config`` refuses an unknown key or a bad value with one line
(``PlannerConfigError``, a ``UserError``), before anything runs; ``twin planners --json`` lists the keys.
A plugin class without ``config_keys`` has its configuration passed through unchecked.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from hrc_errors import UserError

TYPES = ("int", "float", "bool", "str", "table", "list", "str|table")


class PlannerConfigError(UserError, ValueError):
    """An unknown planner configuration key or a value outside its declared type or range."""


@dataclass(frozen=True)
class Key:
    name: str
    type: str
    default: Any = None
    lo: float | None = None
    hi: float | None = None
    help: str = ""
    nullable: bool = False  # None (JSON null) allowed: "off"

    def problem(self, v: Any) -> str | None:
        """Why ``v`` is refused, or None."""
        if v is None:
            return None if self.nullable else f"expected {self._kind()}, got null"
        t = self.type
        if t == "bool":
            return None if isinstance(v, bool) else f"expected true or false, got {v!r}"
        if t in ("int", "float"):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or (t == "int" and not isinstance(v, int)):
                return f"expected {self._kind()}, got {v!r}"
            if not math.isfinite(v):
                return f"must be finite, got {v!r}"
            if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
                return f"must be {self._kind()} in [{_num(self.lo)}, {_num(self.hi)}], got {v!r}"
            return None
        if t == "str":
            return None if isinstance(v, str) and v else f"expected a non-empty string, got {v!r}"
        if t == "table":
            return None if isinstance(v, Mapping) else f"expected a JSON object, got {v!r}"
        if t == "list":
            return None if isinstance(v, list) else f"expected a JSON list, got {v!r}"
        if t == "str|table":
            return None if (isinstance(v, str) and v) or isinstance(v, Mapping) else \
                f"expected a path or a JSON object, got {v!r}"
        return None

    def _kind(self) -> str:
        return {"int": "an integer", "float": "a number"}.get(self.type, self.type)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "type": self.type, "default": self.default}
        if self.lo is not None or self.hi is not None:
            out["range"] = [self.lo, self.hi]
        if self.nullable:
            out["nullable"] = True
        out["help"] = self.help
        return out


def _num(x: float | None) -> str:
    if x is None:
        return "-inf"
    return f"{x:g}" if not (isinstance(x, int) and abs(x) >= 1e6) else str(x)


MAX_SEED = 2**63 - 1
COMMON: tuple[Key, ...] = (
    Key("seed", "int", 0, 0, MAX_SEED, "seed of the planner's random draws (the run's --seed)"),
    Key("predictor", "str", "none", help="human predictor id: none, rule-v1, cnn-v1 (the run's --predictor)"),
)


def keys_of(cls: type) -> tuple[Key, ...] | None:
    """COMMON plus the class's declared keys; None for a class that declares none (a plugin)."""
    declared = getattr(cls, "config_keys", None)
    if declared is None:
        return None
    return COMMON + tuple(declared)


def check_config(planner_id: str, cls: type, config: Mapping[str, Any], where: str = "-P") -> None:
    """Refuse unknown keys and bad values of ``config`` (one line, the first problem)."""
    keys = keys_of(cls)
    if keys is None:
        return
    by_name = {k.name: k for k in keys}
    for name, value in config.items():
        key = by_name.get(name)
        if key is None:
            raise PlannerConfigError(f"{where} {name}: unknown key for {planner_id} (keys: "
                                     f"{', '.join(k.name for k in keys)}; `twin planners --json` describes them)")
        if (msg := key.problem(value)) is not None:
            raise PlannerConfigError(f"{where} {name}: {msg} ({planner_id})")


def keys_json(keys: Iterable[Key] | None) -> list[dict[str, Any]] | None:
    return None if keys is None else [k.to_json() for k in keys]


# Keys shared by MOHGWO and the planners that re-plan with it (planner/mohgwo/front.py MODEL_KEYS, BUDGET_KEYS).
MOHGWO_KEYS: tuple[Key, ...] = (
    Key("selective", "bool", False, help="002 Eq. 7: a plan may leave tasks out (at least one task)"),
    Key("transition_time", "float", 2.0, 0.0, 3600.0, "s between two tasks of one worker (002 t_c)"),
    Key("robot_complexity_weight", "float", 1.5, 0.0, 1e6, "weight of the complexity ratings in the robot's cost"),
    Key("human_complexity_weight", "float", 1.0, 0.0, 1e6, "weight of the complexity ratings in the human's cost"),
    Key("population", "int", None, 1, 10_000, "grey wolves per iteration"),
    Key("iterations", "int", None, 1, 100_000, "MOHGWO iterations"),
    Key("archive", "int", None, 1, 10_000, "Pareto archive size"),
    Key("prefer", "str", None, help="pick a plan by weights, e.g. profit=1,cost=1,time=1", nullable=True),
)
