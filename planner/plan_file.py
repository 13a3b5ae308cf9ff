"""Plan files: one chosen disassembly plan as JSON, written by ``twin plan --out`` and followed by ``fixed-plan-v1``.

Format (``format = "hrc-twin-plan/1"``)::

    {"format": "hrc-twin-plan/1",
     "scenario": "control_box", "planner": "mohgwo-v1", "seed": 0,
     "budget": {"population": 25, "iterations": 40, "archive": 40, "evaluations": 1025},
     "pick": {"rule": "balanced", "index": 3, "weights": null},
     "objectives": {"profit": 136.0, "cost": 151.2, "time": 88.0},
     "sequence": [{"task": "1", "worker": "robot"}, ...],
     "excluded": ["3", "5", ...],
     "vectors": {"sequence": [...], "execution": [...], "robot": [...], "operator": [...]}}

Only ``sequence`` is needed to follow a plan; the rest is provenance.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrc_errors import UserError
from planner.domain import Product, Worker
from planner.rules import may_do, unreachable

FORMAT = "hrc-twin-plan/1"


class PlanError(UserError, ValueError):
    """A plan file that cannot be read or does not fit the product; the message is one line."""


@dataclass(frozen=True)
class Plan:
    sequence: tuple[tuple[str, Worker], ...]
    scenario: str | None = None
    provenance: Mapping[str, Any] = field(default_factory=dict)

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(t for t, _ in self.sequence)


def to_json(plan_sequence, *, scenario: str, planner: str, seed: int, budget: Mapping[str, Any],
            pick: Mapping[str, Any], objectives: Mapping[str, float], excluded=(), vectors=None) -> dict[str, Any]:
    """The plan-file dictionary (see the module docstring)."""
    return {
        "format": FORMAT,
        "scenario": scenario,
        "planner": planner,
        "seed": int(seed),
        "budget": dict(budget),
        "pick": dict(pick),
        "objectives": dict(objectives),
        "sequence": [{"task": t, "worker": w} for t, w in plan_sequence],
        "excluded": list(excluded),
        "vectors": dict(vectors or {}),
    }


def write(path: str | Path, data: Mapping[str, Any]) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return p


def read(source: str | Path | Mapping[str, Any], product: Product | None = None, *,
         allow_partial: bool = False) -> Plan:
    """Parse a plan (path or dict); with ``product``, check it fits (ids, workers, no repeats) and covers the
    product (see :func:`missing`) unless ``allow_partial``."""
    label = "plan"
    if isinstance(source, Mapping):
        data: Any = source
    else:
        label = str(source)
        try:
            data = json.loads(Path(source).read_text(encoding="utf-8"))
        except OSError as exc:
            raise PlanError(f"{label}: file: cannot read ({exc.strerror or exc})") from None
        except UnicodeDecodeError as exc:
            raise PlanError(f"{label}: file: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                            f"{exc.start})") from None
        except json.JSONDecodeError as exc:
            raise PlanError(f"{label}: json: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
        except RecursionError:
            raise PlanError(f"{label}: json: nested too deeply") from None
    if not isinstance(data, Mapping):
        raise PlanError(f"{label}: expected a JSON object")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise PlanError(f"{label}: format: expected {FORMAT!r}, got {fmt!r}")
    seq = data.get("sequence")
    if not isinstance(seq, list) or not seq:
        raise PlanError(f"{label}: sequence: expected a non-empty list of {{task, worker}}")
    out: list[tuple[str, Worker]] = []
    for i, item in enumerate(seq):
        if not isinstance(item, Mapping) or "task" not in item or "worker" not in item:
            raise PlanError(f"{label}: sequence[{i}]: expected {{\"task\": ID, \"worker\": \"human\"|\"robot\"}}")
        tid, w = str(item["task"]), item["worker"]
        if w not in ("human", "robot"):
            raise PlanError(f"{label}: sequence[{i}].worker: expected 'human' or 'robot', got {w!r}")
        out.append((tid, w))
    scenario = data.get("scenario")
    plan = Plan(tuple(out), scenario if isinstance(scenario, str) else None,
                {k: v for k, v in data.items() if k != "sequence"})
    if product is not None:
        check(plan, product, label)
        if not allow_partial and (left := missing(plan, product)):
            shown = ", ".join(repr(t) for t in left[:5]) + (f" and {len(left) - 5} more" if len(left) > 5 else "")
            raise PlanError(f"{label}: sequence: covers {len(product.ids) - len(left)} of {len(product.ids)} tasks "
                            f"of {product.name}; missing {shown} (a plan must do every task or choose between "
                            "AND/OR alternatives, 002 Eq. 16; --allow-partial runs it anyway)")
    return plan


def missing(plan: Plan, product: Product) -> list[str]:
    """Tasks the plan neither does nor rules out: every task is in the sequence or an alternative that the
    sequence's choices exclude (002 Eq. 16, also what a task needing one of them becomes). Product order."""
    done = set(plan.tasks)
    out = done | unreachable(product, frozenset(done))
    return [t for t in product.ids if t not in out]


def check(plan: Plan, product: Product, label: str = "plan") -> None:
    """Raise ``PlanError`` unless every task is known, appears once, suits its worker and keeps Eq. (8)-(9)."""
    if plan.scenario is not None and plan.scenario != product.name:
        raise PlanError(f"{label}: scenario: the plan is for {plan.scenario!r}, not {product.name!r}")
    ids = set(product.ids)
    seen: set[str] = set()
    for i, (tid, w) in enumerate(plan.sequence):
        if tid not in ids:
            raise PlanError(f"{label}: sequence[{i}].task: unknown task id {tid!r} in {product.name}")
        if tid in seen:
            raise PlanError(f"{label}: sequence[{i}].task: task {tid!r} appears twice")
        task = product.task(tid)
        if not may_do(w, task, product.cell):
            why = "hazardous for the human" if w == "human" else "not allowed for the cobot"
            raise PlanError(f"{label}: sequence[{i}].worker: task {tid!r} is {why}")
        clash = [o for o in seen if o in task.exclusive_with or tid in product.task(o).exclusive_with]
        if clash:
            raise PlanError(f"{label}: sequence[{i}].task: task {tid!r} is exclusive with {clash[0]!r} (002 Eq. 8)")
        missing = [a for a in task.after if a not in seen]
        if missing or (task.after_any and not any(a in seen for a in task.after_any)):
            need = missing[0] if missing else " or ".join(task.after_any)
            raise PlanError(f"{label}: sequence[{i}].task: task {tid!r} comes before its predecessor {need} "
                            "(002 Eq. 9)")
        seen.add(tid)
