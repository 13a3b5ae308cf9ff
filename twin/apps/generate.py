"""Seeded families of generated products: the kinds of product users bring, as valid scenario files.

``generate(family, n_tasks, seed)`` returns the text of a scenario TOML file;
the same arguments always give the same bytes. Every family keeps every task
on the table and inside the UR5's reach and the default working range (the
world region ``REGION``), writes its family, seed and drawn parameters in the
file's header, and passes ``twin validate``.

Families (``FAMILIES``):

- ``dense``: a screw field on a grid of pitch 2-5 cm, so the safety ranges of
  neighbouring screws overlap (001 Eq. 1); rusted fraction 0-50 %.
- ``hazard``: a hazardous part (000 Eq. 6: the robot's job) under a ring of
  screws that must come out first, more screws around; some rusted (the human's
  job, 001 Sec. 3.1.1) -- the product that once stalled the twin.
- ``dag``: parts and screws on a deep precedence DAG (000 Eq. 7), layer after layer.
- ``andor``: an AND/OR graph (002): pairs of alternatives (``exclusive_with``,
  002 Eq. 16) and follow-ups that need either of them (``after_any``, 002 Eq. 9).
- ``sequential``: a ``dense`` or ``dag`` product in a sequential cell (000 Sec. II-3).
- ``mixed``: a bit of everything, parallel or sequential, with chances of failure
  on some parts (003 Sec. 4.4).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# World region for task points: on the default 1.0 x 1.2 m table centred at (0.5, 0), 0.27-0.77 m from
# the UR5's shoulder (inside robot_reach 0.85 m and the default working range 0-0.85 m).
REGION = {"x": (0.27, 0.68), "y": (-0.28, 0.28)}
PRODUCT_POSE = (0.45, 0.0, 0.0, 0.0)
MIN_TASKS, MAX_TASKS = 5, 60


class GenerateError(ValueError):
    """A family or size that cannot be generated: one line for the user."""


@dataclass
class _Task:
    id: str
    name: str
    kind: str
    world: tuple[float, float, float]
    condition: str = "normal"
    hazardous: bool = False
    after: list[str] = field(default_factory=list)
    after_any: list[str] = field(default_factory=list)
    exclusive_with: list[str] = field(default_factory=list)
    value: float | None = None
    chance_of_failure: tuple[float, float] | None = None


@dataclass
class _Product:
    tasks: list[_Task]
    mode: str
    params: dict[str, Any]
    description: str


def _clip_region(x: float, y: float) -> tuple[float, float]:
    return (min(max(x, REGION["x"][0]), REGION["x"][1]), min(max(y, REGION["y"][0]), REGION["y"][1]))


def _scatter(rng: np.random.Generator, n: int, taken: list[tuple[float, float]], min_gap: float = 0.02):
    """``n`` points in the region, at least ``min_gap`` from each other and from ``taken``."""
    out: list[tuple[float, float]] = []
    for _ in range(n):
        for _try in range(200):
            p = (float(rng.uniform(*REGION["x"])), float(rng.uniform(*REGION["y"])))
            if all(math.dist(p, q) >= min_gap for q in (*taken, *out)):
                break
        out.append(p)
    return out


def _screw(i: int, xy, rusted: bool, z: float = 0.0) -> _Task:
    cond = "rusted" if rusted else "normal"
    return _Task(f"S{i}", f"Screw S{i} ({cond})", "screw", (round(xy[0], 4), round(xy[1], 4), z), condition=cond)


def _rust(rng: np.random.Generator, n: int, frac: float) -> list[bool]:
    k = int(round(frac * n))
    flags = np.zeros(n, dtype=bool)
    flags[rng.permutation(n)[:k]] = True
    return [bool(f) for f in flags]


def _dense(rng: np.random.Generator, n: int) -> _Product:
    pitch = round(float(rng.uniform(0.02, 0.05)), 4)
    frac = round(float(rng.uniform(0.0, 0.5)), 3)
    cols = int(math.ceil(math.sqrt(n)))
    span_x = REGION["x"][1] - REGION["x"][0]
    span_y = REGION["y"][1] - REGION["y"][0]
    cols = min(cols, int(span_y / pitch) + 1)
    rows = int(math.ceil(n / cols))
    if (rows - 1) * pitch > span_x:
        pitch = round(span_x / max(rows - 1, 1), 4)
    x0 = float(rng.uniform(REGION["x"][0], REGION["x"][1] - (rows - 1) * pitch))
    y0 = float(rng.uniform(REGION["y"][0], REGION["y"][1] - (cols - 1) * pitch))
    rust = _rust(rng, n, frac)
    tasks = [_screw(i + 1, (x0 + (i // cols) * pitch, y0 + (i % cols) * pitch), rust[i]) for i in range(n)]
    return _Product(tasks, "parallel", {"pitch_m": pitch, "rusted_fraction": frac, "grid": [rows, cols]},
                    f"dense screw field, {n} screws at {pitch * 100:.1f} cm pitch")


def _hazard(rng: np.random.Generator, n: int) -> _Product:
    frac = round(float(rng.uniform(0.1, 0.5)), 3)
    ring_n = max(3, min(n - 1, int(rng.integers(4, 9))))
    radius = round(float(rng.uniform(0.05, 0.12)), 4)
    cx = float(rng.uniform(REGION["x"][0] + radius, REGION["x"][1] - radius))
    cy = float(rng.uniform(REGION["y"][0] + radius, REGION["y"][1] - radius))
    rest = n - 1 - ring_n
    rust = _rust(rng, ring_n + rest, frac)
    tasks: list[_Task] = []
    for k in range(ring_n):
        a = 2 * math.pi * k / ring_n
        tasks.append(_screw(k + 1, _clip_region(cx + radius * math.cos(a), cy + radius * math.sin(a)), rust[k]))
    ring_ids = [t.id for t in tasks]
    part = _Task("P1", "Hazardous part (robot only)", "part", (round(cx, 4), round(cy, 4), 0.03), hazardous=True,
                 after=ring_ids)
    pts = _scatter(rng, rest, [(t.world[0], t.world[1]) for t in tasks] + [(cx, cy)])
    for j, xy in enumerate(pts):
        tasks.append(_screw(ring_n + j + 1, xy, rust[ring_n + j]))
    tasks.append(part)
    return _Product(tasks, "parallel", {"ring_screws": ring_n, "ring_radius_m": radius, "rusted_fraction": frac,
                                        "hazard_at": [round(cx, 4), round(cy, 4)]},
                    f"hazardous part under {ring_n} screws, {rest} more screws")


def _dag(rng: np.random.Generator, n: int, mode: str = "parallel") -> _Product:
    depth = int(rng.integers(3, max(4, min(9, n // 2 + 1))))
    frac = round(float(rng.uniform(0.0, 0.4)), 3)
    layers = np.array_split(np.arange(n), depth)
    pts = _scatter(rng, n, [])
    rust = _rust(rng, n, frac)
    tasks: list[_Task] = []
    prev: list[str] = []
    for li, layer in enumerate(layers):
        cur = []
        for i in layer:
            i = int(i)
            is_part = bool(rng.random() < 0.3) and li > 0
            if is_part:
                t = _Task(f"P{i + 1}", f"Part P{i + 1}", "part", (round(pts[i][0], 4), round(pts[i][1], 4), 0.03))
            else:
                t = _screw(i + 1, pts[i], rust[i])
            if prev:
                k = int(rng.integers(1, min(2, len(prev)) + 1))
                t.after = sorted(str(x) for x in rng.choice(prev, size=k, replace=False))
            tasks.append(t)
            cur.append(t.id)
        prev = cur
    return _Product(tasks, mode, {"depth": depth, "rusted_fraction": frac},
                    f"{depth}-layer precedence DAG of {n} tasks")


def _andor(rng: np.random.Generator, n: int) -> _Product:
    mode = "sequential" if rng.random() < 0.5 else "parallel"
    pairs = max(1, min(n // 3, int(rng.integers(1, max(2, n // 3) + 1))))
    pts = _scatter(rng, n, [])
    tasks: list[_Task] = [_Task("P1", "Cover", "part", (round(pts[0][0], 4), round(pts[0][1], 4), 0.03), value=2.0)]
    i = 1
    for k in range(pairs):
        if i + 3 > n:
            break
        a = _Task(f"A{k + 1}", f"Alternative A{k + 1}", "part", (round(pts[i][0], 4), round(pts[i][1], 4), 0.02),
                  after=["P1"], value=round(float(rng.uniform(5, 40)), 1))
        b = _Task(f"B{k + 1}", f"Alternative B{k + 1}", "part",
                  (round(pts[i + 1][0], 4), round(pts[i + 1][1], 4), 0.02), after=["P1"],
                  value=round(float(rng.uniform(5, 40)), 1))
        a.exclusive_with, b.exclusive_with = [b.id], [a.id]
        f = _Task(f"F{k + 1}", f"Follow-up F{k + 1}", "part", (round(pts[i + 2][0], 4), round(pts[i + 2][1], 4), 0.02),
                  after_any=[a.id, b.id], value=round(float(rng.uniform(1, 20)), 1))
        tasks += [a, b, f]
        i += 3
    while i < n:
        tasks.append(_screw(i + 1, pts[i], bool(rng.random() < 0.2)))
        tasks[-1].after = ["P1"]
        i += 1
    return _Product(tasks, mode, {"alternative_pairs": pairs}, f"AND/OR graph with {pairs} alternative pairs")


def _sequential(rng: np.random.Generator, n: int) -> _Product:
    base = _dense(rng, n) if rng.random() < 0.5 else _dag(rng, n)
    base.mode = "sequential"
    base.params["base"] = "dense" if base.description.startswith("dense") else "dag"
    base.description += ", sequential cell"
    return base


def _mixed(rng: np.random.Generator, n: int) -> _Product:
    mode = "sequential" if rng.random() < 0.3 else "parallel"
    frac = round(float(rng.uniform(0.0, 0.5)), 3)
    pts = _scatter(rng, n, [], min_gap=0.03)
    rust = _rust(rng, n, frac)
    tasks: list[_Task] = []
    for i in range(n):
        if rng.random() < 0.25:
            t = _Task(f"P{i + 1}", f"Part P{i + 1}", "part", (round(pts[i][0], 4), round(pts[i][1], 4), 0.03),
                      hazardous=bool(rng.random() < 0.3))
            if rng.random() < 0.5:
                lo = round(float(rng.uniform(0.0, 0.3)), 3)
                t.chance_of_failure = (lo, round(lo + float(rng.uniform(0.0, 0.2)), 3))
        else:
            t = _screw(i + 1, pts[i], rust[i])
        if tasks and rng.random() < 0.4:
            t.after = [tasks[int(rng.integers(len(tasks)))].id]
        tasks.append(t)
    return _Product(tasks, mode, {"rusted_fraction": frac}, f"mixed product of {n} tasks")


FAMILIES: dict[str, Callable[[np.random.Generator, int], _Product]] = {
    "dense": _dense, "hazard": _hazard, "dag": _dag, "andor": _andor, "sequential": _sequential, "mixed": _mixed,
}


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(round(v, 6))
    return str(v)


def generate(family: str, n_tasks: int, seed: int) -> str:
    """The scenario file (TOML text) of ``family`` with ``n_tasks`` tasks drawn from ``seed``."""
    if family not in FAMILIES:
        raise GenerateError(f"--family: unknown family {family!r}; known: {', '.join(FAMILIES)}")
    if not MIN_TASKS <= n_tasks <= MAX_TASKS:
        raise GenerateError(f"--tasks: expected {MIN_TASKS}-{MAX_TASKS}, got {n_tasks}")
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, n_tasks, list(FAMILIES).index(family)])
    prod = FAMILIES[family](rng, n_tasks)
    name = f"gen-{family}-{n_tasks}-s{seed}"
    px, py, pz, _ = PRODUCT_POSE
    params = ", ".join(f"{k} = {_fmt(v)}" for k, v in prod.params.items())
    lines = [
        f"# Generated by `twin generate --family {family} --tasks {n_tasks} --seed {seed}` (twin.apps.generate).",
        f"# family = {family}; seed = {seed}; tasks = {n_tasks}; mode = {prod.mode}",
        f"# parameters: {params}",
        "# Positions are in the product frame (product_pose below); every task is on the table and inside",
        "# the UR5's reach and working range.",
        "",
        "[product]",
        f"name = {_fmt(name)}",
        f"description = {_fmt(prod.description)}",
        f"source = {_fmt(f'twin.apps.generate family {family}, seed {seed}')}",
        "",
        "[cell]",
        f"mode = {_fmt(prod.mode)}",
        f"product_pose = {_fmt(list(PRODUCT_POSE))}",
        "human_start = [0.85, 0.0, 0.10]",
        "robot_start = [0.30, -0.25, 0.30]",
        "",
        "[run]",
        f"seed = {int(seed)}",
    ]
    for t in prod.tasks:
        x, y, z = t.world
        screw = t.kind == "screw"
        human_time = (8.0 if t.condition == "rusted" else 6.0) if screw else 10.0
        robot_time = 2.0 if screw else 8.0
        lines += ["", "[[task]]", f"id = {_fmt(t.id)}", f"name = {_fmt(t.name)}", f"kind = {_fmt(t.kind)}",
                  f"position = {_fmt([round(x - px, 4), round(y - py, 4), round(z - pz, 4)])}",
                  f"condition = {_fmt(t.condition)}", f"human_time = {human_time}", f"robot_time = {robot_time}"]
        if t.hazardous:
            lines.append("hazardous = true")
        for key in ("after", "after_any", "exclusive_with"):
            if getattr(t, key):
                lines.append(f"{key} = {_fmt(getattr(t, key))}")
        if t.value is not None:
            lines.append(f"value = {t.value}")
        if t.chance_of_failure is not None:
            lines.append(f"chance_of_failure = {_fmt(list(t.chance_of_failure))}")
    return "\n".join(lines) + "\n"


def generate_product(family: str, n_tasks: int, seed: int):
    """The generated scenario loaded (``twin.core.scenario.Scenario``), without touching the disk."""
    import tomllib

    from twin.core.scenario import from_dict

    return from_dict(tomllib.loads(generate(family, n_tasks, seed)), f"<{family}-{n_tasks}-s{seed}>")


def generated_products(families: Iterable[str] | None = None, sizes: Iterable[int] = (6, 14),
                       seeds: Iterable[int] = (0, 1)) -> list:
    """A list of generated ``Product``s (every family x size x seed), e.g. for ``planner.check.check_planner``."""
    return [generate_product(f, n, s).product for f in (families or FAMILIES) for n in sizes for s in seeds]
