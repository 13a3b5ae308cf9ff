"""Scenario files: TOML in, typed and validated ``Scenario`` out.

A scenario file has a ``[product]`` table, a ``[cell]`` table, an optional
``[run]`` table, an optional ``[human]`` table (the operator: stance, stature,
handedness, speeds; ``twin.core.operator``) and one ``[[task]]`` table per task. Task positions are given
in the product frame (``cell.product_pose`` = x, y, z, yaw in degrees) and
resolved into the world frame (robot base at the origin, z up, metres).

Every problem is collected before anything runs and reported as one line
``FILE: WHERE.FIELD: problem`` (``WHERE`` is a task id, ``cell``, ``product``
or ``run``); ``ScenarioError`` carries them all.
"""

from __future__ import annotations

import importlib.resources
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from hrc_errors import UserError
from planner.domain import CONTACT_KINDS, CellSpec, Product, Task
from planner.rules import robot_may_do
from twin.core.operator import HumanSpec
from twin.core.operator import resolve as resolve_operator

# Package data (importlib.resources): the same folder in a checkout, an editable install and a wheel.
SCENARIO_DIR = Path(str(importlib.resources.files("twin") / "scenarios"))
DIRECTIONS = ("x+", "x-", "y+", "y-", "z+", "z-")
# Most tasks a product may have: the cell's MuJoCo model holds one body per task, and the planners'
# rounds grow with the task count. 1 000 runs in `twin run`; 10 000 does not (MuJoCo's arena overflows).
MAX_TASKS = 1000
MAX_TASK_TIME_S = 86400.0


class ScenarioError(UserError):
    """All problems found in one or more scenario files, one line each."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass(frozen=True)
class RunConfig:
    """Optional ``[run]`` table: defaults a command line may override."""

    planner: str = "greedy-v1"
    predictor: str = "none"
    seed: int = 0
    macro_step: float = 0.01
    horizon: int = 3


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path
    product: Product
    run: RunConfig = field(default_factory=RunConfig)
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    human: HumanSpec | None = None  # None: the defaults for this cell (twin.core.operator.default_stance)

    @property
    def operator(self) -> HumanSpec:
        """The ``[human]`` table resolved (defaults where it gives none)."""
        if self.human is not None:
            return self.human
        return resolve_operator({}, self.product.cell, None, _never)


def _never(where: str, fld: str, msg: str) -> None:
    raise AssertionError(f"{where}.{fld}: {msg}")


# --- field specifications -------------------------------------------------------------

def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _vec(n: int):
    def check(v: Any) -> str | None:
        if not isinstance(v, list) or len(v) != n or not all(_num(x) for x in v):
            return f"expected a list of {n} numbers, got {v!r}"
        if not all(math.isfinite(x) for x in v):
            return f"must be finite, got {v!r}"
        return None
    return check


def _pos_number(allow_zero: bool = True):
    def check(v: Any) -> str | None:
        if not _num(v):
            return f"expected a number, got {v!r}"
        if math.isnan(v) or math.isinf(v):
            return f"must be finite, got {v!r}"
        if v < 0 or (v == 0 and not allow_zero):
            return f"must be {'>= 0' if allow_zero else '> 0'}, got {v!r}"
        return None
    return check


def _range(lo: float, hi: float, why: str):
    """A finite number in [lo, hi]; ``why`` names the component whose range it is."""
    def check(v: Any) -> str | None:
        if not _num(v):
            return f"expected a number, got {v!r}"
        if not math.isfinite(v):
            return f"must be finite, got {v!r}"
        if v < lo:
            return f"must be >= {lo:g} ({why}), got {v!r}"
        if v > hi:
            return f"must be <= {hi:g} ({why}), got {v!r}"
        return None
    return check


def _human_start(v: Any) -> str | None:
    if (msg := _vec(3)(v)) is not None:
        return msg
    if not (all(-10 <= x <= 10 for x in v[:2]) and 0 <= v[2] <= 10):
        return f"must lie in x, y in [-10, 10] m and z in [0, 10] m (the human FMU's x0, y0, z0), got {v!r}"
    return None


def _seed(v: Any) -> str | None:
    if (msg := _int(v)) is not None:
        return msg
    return None if 0 <= v <= 2**63 - 1 else f"must be an integer in [0, 2**63 - 1], got {v!r}"


def _macro_step(v: Any) -> str | None:
    from twin.core.options import macro_step_problem

    return macro_step_problem(v)


def _horizon(v: Any) -> str | None:
    if (msg := _int(v)) is not None:
        return msg
    return None if 1 <= v <= 50 else f"must be an integer in [1, 50], got {v!r}"


def _predictor(v: Any) -> str | None:
    from planner.predictor import KNOWN

    return None if v in KNOWN else f"unknown predictor {v!r}; known: {', '.join(KNOWN)}"


def _str(v: Any) -> str | None:
    return None if isinstance(v, str) else f"expected a string, got {v!r}"


def _bool(v: Any) -> str | None:
    return None if isinstance(v, bool) else f"expected true or false, got {v!r}"


def _int(v: Any) -> str | None:
    return None if isinstance(v, int) and not isinstance(v, bool) else f"expected an integer, got {v!r}"


def _enum(*choices: str):
    def check(v: Any) -> str | None:
        return None if v in choices else f"expected one of {', '.join(choices)}, got {v!r}"
    return check


def _str_list(v: Any) -> str | None:
    if not isinstance(v, list) or not all(isinstance(x, (str, int)) and not isinstance(x, bool) for x in v):
        return f"expected a list of task ids, got {v!r}"
    return None


def _str_table(v: Any) -> str | None:
    if not isinstance(v, dict) or not all(isinstance(x, str) for x in v.values()):
        return f"expected a table of level names, got {v!r}"
    return None


def _range01(v: Any) -> str | None:
    if not isinstance(v, list) or len(v) != 2 or not all(_num(x) for x in v):
        return f"expected [low, high], got {v!r}"
    lo, hi = v
    if not (0.0 <= lo <= hi <= 1.0):
        return f"expected 0 <= low <= high <= 1, got {v!r}"
    return None


def _directions(v: Any) -> str | None:
    if not isinstance(v, list) or not all(x in DIRECTIONS for x in v):
        return f"expected a list from {', '.join(DIRECTIONS)}, got {v!r}"
    return None


def _contacts(v: Any) -> str | None:
    if not isinstance(v, dict):
        return f"expected a table {{other = {{direction = kind}}}}, got {v!r}"
    for other, per_dir in v.items():
        if not isinstance(per_dir, dict):
            return f"{other}: expected a table {{direction = kind}}, got {per_dir!r}"
        for d, kind in per_dir.items():
            if d not in DIRECTIONS:
                return f"{other}: unknown direction {d!r} (expected one of {', '.join(DIRECTIONS)})"
            if kind not in CONTACT_KINDS:
                return f"{other}.{d}: unknown contact kind {kind!r} (expected one of {', '.join(CONTACT_KINDS)})"
    return None


TASK_FIELDS: dict[str, tuple[Any, bool]] = {
    # name: (checker, required)
    "id": (lambda v: None if isinstance(v, (str, int)) and not isinstance(v, bool) else f"expected a string, got {v!r}", True),
    "name": (_str, True),
    "kind": (_enum("screw", "part"), True),
    "position": (_vec(3), True),
    "condition": (_enum("normal", "rusted"), False),
    "hazardous": (_bool, False),
    # A task longer than a day is a typo (and the human FMU's work_time input stops at 86 400 s).
    "human_time": (_range(0.0, MAX_TASK_TIME_S, "at most a day, the human FMU's work_time range"), True),
    "robot_time": (_range(0.0, MAX_TASK_TIME_S, "at most a day"), True),
    "after": (_str_list, False),
    "module": (_str, False),
    "exclusive_with": (_str_list, False),
    "after_any": (_str_list, False),
    "value": (lambda v: None if _num(v) and math.isfinite(v) else f"expected a finite number, got {v!r}", False),
    "complexity": (_str_table, False),
    "strain": (_str_table, False),
    "directions": (_directions, False),
    "contacts": (_contacts, False),
    "chance_of_failure": (_range01, False),
    "robot_able": (_bool, False),
}

CELL_FIELDS: dict[str, Any] = {
    "robot_base": _vec(3),
    "robot_start": _vec(3),
    "human_start": _human_start,
    "table_center": _vec(3),
    "table_size": _vec(2),
    "product_pose": _vec(4),
    # Ranges of the human FMU's parameters (fmus/human_motion/modelDescription.xml).
    "hand_speed": _range(1e-6, 10.0, "the human FMU's hand_speed range, m/s"),
    "ee_speed": _range(1e-3, 10.0, "m/s"),
    "sr1": _range(1e-6, 5.0, "the human FMU's sr1 range, m"),
    "sr2": _range(1e-6, 5.0, "the human FMU's sr2 range, m"),
    "tau": _range(0.0, 1e3, "m per s of effort"),
    "comfort_distance": _range(0.0, 5.0, "the human FMU's comfort_distance range, m"),
    "robot_reach": _range(1e-3, 5.0, "m"),
    "shoulder_height": _range(0.0, 5.0, "m"),
    "working_range": _vec(2),
    "mode": _enum("parallel", "sequential"),
    "cobot_may_remove_rusted": _bool,
    "finish_modules": _bool,
}

PRODUCT_FIELDS: dict[str, tuple[Any, bool]] = {
    "name": (_str, True),
    "description": (_str, False),
    "source": (_str, False),
    "directions": (_directions, False),
}

RUN_FIELDS: dict[str, Any] = {
    "planner": _str,
    "predictor": _predictor,
    "seed": _seed,
    "macro_step": _macro_step,
    "horizon": _horizon,
}


# --- loading ---------------------------------------------------------------------------

def resolve(name_or_path: str | Path) -> Path:
    """A shipped scenario name (``hdd``) or a path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    if str(name_or_path) in shipped_names():  # a bare name only: "../x" is not a shipped scenario
        return SCENARIO_DIR / f"{name_or_path}.toml"
    known = ", ".join(shipped_names())
    raise ScenarioError([f"{name_or_path}: scenario: no such file or shipped scenario (shipped: {known})"])


def shipped_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def read_toml(path: Path, label: str, error: type[Exception] = ScenarioError) -> tuple[dict[str, Any], str]:
    """A TOML file's table and text; an unreadable or malformed file is one ``error([line])``."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error([f"{label}: file: cannot read ({exc.strerror or exc})"]) from None
    except UnicodeDecodeError as exc:
        raise error([f"{label}: file: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})"]) \
            from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise error([f"{label}: toml: {exc}"]) from None
    except RecursionError:
        raise error([f"{label}: toml: nested too deeply"]) from None


def load(name_or_path: str | Path) -> Scenario:
    path = resolve(name_or_path)
    label = path.name if path.parent == SCENARIO_DIR else str(path)
    data, _ = read_toml(path, label)
    return from_dict(data, label, path)


def load_many(paths: list[str | Path]) -> list[Scenario]:
    """Load several files, collecting every file's problems before raising."""
    problems: list[str] = []
    out: list[Scenario] = []
    for p in paths:
        try:
            out.append(load(p))
        except ScenarioError as exc:
            problems += exc.problems
    if problems:
        raise ScenarioError(problems)
    return out


def from_dict(data: dict[str, Any], label: str = "<scenario>", path: Path | None = None) -> Scenario:
    problems: list[str] = []

    def bad(where: str, fld: str, msg: str) -> None:
        problems.append(f"{label}: {where}.{fld}: {msg}")

    for key in data:
        if key not in ("product", "cell", "run", "human", "task"):
            bad("file", key, "unknown key (expected product, cell, run, human, task)")

    # product
    prod = data.get("product", {})
    if not isinstance(prod, dict):
        bad("product", "product", "expected a table")
        prod = {}
    for key in prod:
        if key not in PRODUCT_FIELDS:
            bad("product", key, f"unknown key (expected one of {', '.join(PRODUCT_FIELDS)})")
    for key, (check, required) in PRODUCT_FIELDS.items():
        if key in prod:
            if (msg := check(prod[key])) is not None:
                bad("product", key, msg)
        elif required:
            bad("product", key, "missing")

    # cell
    cell_raw = data.get("cell", {})
    if not isinstance(cell_raw, dict):
        bad("cell", "cell", "expected a table")
        cell_raw = {}
    cell_kwargs: dict[str, Any] = {}
    for key, value in cell_raw.items():
        if key not in CELL_FIELDS:
            bad("cell", key, f"unknown key (expected one of {', '.join(CELL_FIELDS)})")
            continue
        if (msg := CELL_FIELDS[key](value)) is not None:
            bad("cell", key, msg)
            continue
        cell_kwargs[key] = tuple(float(x) for x in value) if isinstance(value, list) else value
    for k in ("hand_speed", "ee_speed", "sr1", "sr2", "tau", "comfort_distance", "robot_reach", "shoulder_height"):
        if k in cell_kwargs:
            cell_kwargs[k] = float(cell_kwargs[k])
    cell = CellSpec(**cell_kwargs)
    if cell.sr2 < cell.sr1:
        bad("cell", "sr2", f"must be >= sr1 ({cell.sr1}) (001 Eq. 1: SR2 = k_s * SR1, k_s > 1)")

    # run
    run_raw = data.get("run", {})
    run_kwargs: dict[str, Any] = {}
    if not isinstance(run_raw, dict):
        bad("run", "run", "expected a table")
        run_raw = {}
    for key, value in run_raw.items():
        if key not in RUN_FIELDS:
            bad("run", key, f"unknown key (expected one of {', '.join(RUN_FIELDS)})")
        elif (msg := RUN_FIELDS[key](value)) is not None:
            bad("run", key, msg)
        else:
            run_kwargs[key] = value
    run = RunConfig(**run_kwargs)

    # the operator
    human = resolve_operator(data.get("human"), cell, path.parent if path is not None else None, bad)

    # tasks
    raw_tasks = data.get("task", [])
    if not isinstance(raw_tasks, list) or not raw_tasks:
        bad("file", "task", "expected at least one [[task]] table")
        raw_tasks = []
    elif len(raw_tasks) > MAX_TASKS:
        bad("file", "task", f"{len(raw_tasks)} tasks: at most {MAX_TASKS} per product (one MuJoCo body per task)")
        raw_tasks = []
    tasks: list[Task] = []
    seen: dict[str, int] = {}
    for i, rt in enumerate(raw_tasks):
        where = f"task[{i}]"
        if not isinstance(rt, dict):
            bad(where, "task", "expected a table")
            continue
        if "id" in rt and isinstance(rt["id"], (str, int)) and not isinstance(rt["id"], bool):
            where = str(rt["id"])
        ok = True
        for key in rt:
            if key not in TASK_FIELDS:
                bad(where, key, f"unknown key (expected one of {', '.join(TASK_FIELDS)})")
                ok = False
        for key, (check, required) in TASK_FIELDS.items():
            if key in rt:
                if (msg := check(rt[key])) is not None:
                    bad(where, key, msg)
                    ok = False
            elif required:
                bad(where, key, "missing")
                ok = False
        if not ok:
            continue
        tid = str(rt["id"])
        if tid in seen:
            bad(tid, "id", f"duplicate id (also task[{seen[tid]}])")
            continue
        seen[tid] = i
        tasks.append(_make_task(rt, cell))

    ids = {t.id for t in tasks}
    if tasks and not problems:
        for t in tasks:
            for a in t.after:
                if a not in ids:
                    bad(t.id, "after", f"unknown task id {a!r}")
                elif a == t.id:
                    bad(t.id, "after", "a task cannot come after itself")
            for e in t.exclusive_with:
                if e not in ids:
                    bad(t.id, "exclusive_with", f"unknown task id {e!r}")
            for a in t.after_any:
                if a not in ids or a == t.id:
                    bad(t.id, "after_any", f"unknown task id {a!r}" if a not in ids else "a task cannot come after itself")
            for other in t.contacts:
                if other not in ids:
                    bad(t.id, "contacts", f"unknown task id {other!r}")
            if t.hazardous and not robot_may_do(t, cell):
                why = "rusted screw" if t.rusted and t.robot_able else "robot_able = false"
                bad(t.id, "hazardous", f"nobody may do this task: hazardous for the human and the cobot cannot ({why})")
            _check_geometry(t, cell, bad)
        cyc = find_cycle(tasks)
        if cyc:
            bad(cyc[0], "after", "precedence cycle " + " -> ".join(cyc))

    if problems:
        raise ScenarioError(problems)
    product = Product(
        name=prod["name"],
        tasks=tuple(tasks),
        cell=cell,
        description=prod.get("description", ""),
        directions=tuple(prod.get("directions", ())),
    )
    return Scenario(name=prod["name"], path=path or Path(label), product=product, run=run, raw=data, human=human)


def _make_task(rt: dict[str, Any], cell: CellSpec) -> Task:
    x, y, z = (float(v) for v in rt["position"])
    px, py, pz, yaw_deg = cell.product_pose
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    world = (px + c * x - s * y, py + s * x + c * y, pz + z)
    cof = rt.get("chance_of_failure")
    return Task(
        id=str(rt["id"]),
        name=rt["name"],
        kind=rt["kind"],
        position=world,
        condition=rt.get("condition", "normal"),
        hazardous=rt.get("hazardous", False),
        human_time=float(rt["human_time"]),
        robot_time=float(rt["robot_time"]),
        after=tuple(str(a) for a in rt.get("after", [])),
        module=rt.get("module", ""),
        exclusive_with=tuple(str(a) for a in rt.get("exclusive_with", [])),
        after_any=tuple(str(a) for a in rt.get("after_any", [])),
        value=float(rt.get("value", 0.0)),
        complexity=dict(rt.get("complexity", {})),
        strain=dict(rt.get("strain", {})),
        directions=tuple(rt.get("directions", [])),
        contacts={str(k): dict(v) for k, v in rt.get("contacts", {}).items()},
        chance_of_failure=(float(cof[0]), float(cof[1])) if cof else None,
        robot_able=rt.get("robot_able", True),
    )


def _check_geometry(t: Task, cell: CellSpec, bad) -> None:
    cx, cy, cz = cell.table_center
    lx, ly = cell.table_size
    x, y, z = t.position
    if abs(x - cx) > lx / 2 + 1e-9 or abs(y - cy) > ly / 2 + 1e-9:
        bad(t.id, "position", f"off the table: world ({x:.3f}, {y:.3f}) outside {lx} x {ly} m centred at ({cx}, {cy})")
    if z < cz - 1e-9:
        bad(t.id, "position", f"below the table top: world z {z:.3f} < {cz}")
    if t.robot_able:
        bx, by, bz = cell.robot_base
        r = math.dist((x, y, z), (bx, by, bz + cell.shoulder_height))
        if r > cell.robot_reach:
            bad(t.id, "position", f"beyond the UR5's reach: {r:.3f} m from the shoulder > {cell.robot_reach} m "
                "(set robot_able = false if only the human may do it)")


def find_cycle(tasks: list[Task]) -> list[str] | None:
    """A precedence cycle as ids ``[a, b, ..., a]`` (a must come after b ...), or None.

    Iterative depth-first search: a chain of any length, in any order, never reaches Python's recursion limit.
    """
    after = {t.id: [a for a in t.after] for t in tasks}
    color: dict[str, int] = {}
    for t in tasks:
        if color.get(t.id, 0):
            continue
        path: list[str] = [t.id]
        on_path = {t.id: 0}
        iters = [iter(after[t.id])]
        color[t.id] = 1
        while iters:
            m = next(iters[-1], None)
            if m is None:
                iters.pop()
                n = path.pop()
                del on_path[n]
                color[n] = 2
                continue
            if m not in after:
                continue
            if color.get(m) == 1:
                return path[on_path[m]:] + [m]
            if color.get(m, 0) == 0:
                color[m] = 1
                on_path[m] = len(path)
                path.append(m)
                iters.append(iter(after[m]))
    return None


def with_cell(scenario: Scenario, **changes: Any) -> Scenario:
    """A copy with cell fields replaced (e.g. ``mode='sequential'``)."""
    product = scenario.product
    new = Product(product.name, product.tasks, replace(product.cell, **changes), product.description,
                  product.directions)
    return replace(scenario, product=new)


def cell_field_names() -> list[str]:
    return [f.name for f in fields(CellSpec)]
