"""Sweep files: TOML in, validated ``Sweep`` out, expanded into one ``Episode`` per grid point.

A sweep file names the experiment and the axes of its grid::

    name = "planners-small"          # the folder: logs/<name>/
    engine = "twin"                  # "twin" (co-simulation, default) or "evaluator" (kinematic)
    planners = ["greedy-v1", "rhc-v1"]
    scenarios = ["toybox", "scenarios/screws3.toml"]   # shipped names, or paths relative to this file
    seeds = [0, 1, 2]
    mcap = false                     # twin: write run.mcap and can.log per episode (summary.json always)
    rerun = false                    # twin, with mcap: also write run.rrd
    max_sim_time = 600.0             # twin: stop an episode after this many simulated seconds
    failures = false                 # evaluator: draw robot failures from chance_of_failure
    max_episodes = 10000             # refuse a grid larger than this (default 10 000)

    [grid]                           # optional parameter axes
    horizon = [2, 3]                 # receding horizon N (rhc-v1, 000 Sec. IV)
    predictor = ["none", "rule-v1"]  # human predictor (000 Sec. III)
    mode = ["parallel", "sequential"]
    supervisor = ["none", "policies/cautious.toml"]   # twin: a scripted supervisor per episode (twin.live.policy)

The grid is the Cartesian product planners x scenarios x seeds x every
``[grid]`` axis, in that nesting order (the order of the results table).

Every problem is collected before anything runs and reported like a scenario
file's, one line ``FILE: FIELD: problem``; ``SweepError`` is a
``ScenarioError`` so the command line prints them the same way (exit 2).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.core.scenario import ScenarioError, read_toml

ENGINES = ("twin", "evaluator")
MODES = ("parallel", "sequential")
GRID_KEYS = ("horizon", "predictor", "mode", "supervisor")
TOP_KEYS = ("name", "description", "engine", "planners", "scenarios", "seeds", "mcap", "rerun", "max_sim_time",
            "failures", "grid", "max_episodes")
# Largest grid a sweep may expand to unless the file (max_episodes) or `twin experiment --max-episodes` says
# otherwise: every episode is held in memory before the first runs.
MAX_EPISODES = 10_000
MAX_EPISODES_CEILING = 10_000_000
# Planners that need a per-run input a grid cannot give (a plan file).
NOT_SWEEPABLE = {"fixed-plan-v1": "executes a plan file (twin run --plan); a sweep has none to give it"}


class SweepError(ScenarioError):
    """All problems found in a sweep file, one line each (printed like a scenario file's)."""


@dataclass(frozen=True)
class Episode:
    """One grid point: what to run and where its bundle goes.

    ``identity()`` is what makes a finished ``summary.json`` belong to this
    episode; the output folder is deliberately not part of it, so a sweep
    folder can be moved and still resumed.
    """

    id: str
    engine: str
    scenario: str  # the product's name
    scenario_ref: str  # shipped name or absolute path, as ``twin.core.scenario.load`` takes it
    planner: str
    seed: int
    params: dict[str, Any]
    mcap: bool
    rerun: bool
    max_sim_time: float
    failures: bool
    out_dir: str

    def identity(self) -> dict[str, Any]:
        return {"id": self.id, "engine": self.engine, "scenario": self.scenario, "planner": self.planner,
                "seed": self.seed, "params": dict(self.params), "mcap": self.mcap, "rerun": self.rerun,
                "max_sim_time": self.max_sim_time, "failures": self.failures}

    def to_dict(self) -> dict[str, Any]:
        return {**self.identity(), "scenario_ref": self.scenario_ref, "out_dir": self.out_dir}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Episode:
        return Episode(id=d["id"], engine=d["engine"], scenario=d["scenario"], scenario_ref=d["scenario_ref"],
                       planner=d["planner"], seed=int(d["seed"]), params=dict(d["params"]), mcap=bool(d["mcap"]),
                       rerun=bool(d["rerun"]), max_sim_time=float(d["max_sim_time"]),
                       failures=bool(d["failures"]), out_dir=d["out_dir"])


@dataclass(frozen=True)
class Sweep:
    name: str
    path: Path
    engine: str
    planners: tuple[str, ...]
    scenarios: tuple[tuple[str, str], ...]  # (product name, reference for load)
    seeds: tuple[int, ...]
    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    mcap: bool = False
    rerun: bool = False
    max_sim_time: float = 1800.0
    failures: bool = False
    description: str = ""
    text: str = ""

    def folder(self, logs: Path) -> Path:
        return Path(logs).resolve() / self.name

    def episodes(self, logs: Path) -> list[Episode]:
        """Every grid point, in table order: planners x scenarios x seeds x grid axes."""
        root = self.folder(logs)
        axes = [k for k in GRID_KEYS if k in self.grid]
        out = []
        for planner, (scenario, ref), seed, *values in itertools.product(
                self.planners, self.scenarios, self.seeds, *(self.grid[k] for k in axes)):
            params = dict(zip(axes, values, strict=True))
            eid = episode_id(scenario, planner, seed, params)
            out.append(Episode(id=eid, engine=self.engine, scenario=scenario, scenario_ref=ref, planner=planner,
                               seed=seed, params=params, mcap=self.mcap, rerun=self.rerun,
                               max_sim_time=self.max_sim_time, failures=self.failures, out_dir=str(root / eid)))
        return out


def episode_id(scenario: str, planner: str, seed: int, params: dict[str, Any]) -> str:
    """``<scenario>_<planner>_s<seed>[_<key>=<value>...]``: ids use hyphens, so underscores separate fields."""
    from twin.core.runfolder import safe_name

    # The product name is the user's: one sanitised path component (no "..", no leading dot).
    parts = [safe_name(scenario), planner, f"s{seed}"] + [f"{k}={Path(v).stem if k == 'supervisor' else v}"
                                                          for k, v in params.items()]
    return "_".join(str(p).replace("/", "-").replace(" ", "-") for p in parts)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def load_sweep(path: str | Path, max_episodes: int | None = None) -> Sweep:
    """Read and validate a sweep file; raise ``SweepError`` with every problem found."""
    path = Path(path)
    label = str(path)
    data, text = read_toml(path, label, SweepError)
    return from_dict(data, label, path, text, max_episodes=max_episodes)


def _first_index(values: list[Any]) -> list[int]:
    """For each value the index of its first occurrence, in linear time (TOML values made hashable)."""
    import json

    first: dict[Any, int] = {}
    out = []
    for i, v in enumerate(values):
        try:
            key = (type(v).__name__, v) if not isinstance(v, (list, dict)) else json.dumps(v, sort_keys=True)
            hash(key)
        except TypeError:
            key = repr(v)
        out.append(first.setdefault(key, i))
    return out


def from_dict(data: dict[str, Any], label: str, path: Path, text: str = "", *,
              max_episodes: int | None = None) -> Sweep:
    from planner.registry import available_planners, load_class

    problems: list[str] = []

    def bad(fld: str, msg: str) -> None:
        problems.append(f"{label}: {fld}: {msg}")

    for key in data:
        if key not in TOP_KEYS:
            bad(key, f"unknown key (expected one of {', '.join(TOP_KEYS)})")

    name = data.get("name")
    if name is None:
        bad("name", "missing (the sweep's folder under logs/)")
    elif not isinstance(name, str) or not name.strip():
        bad("name", f"expected a non-empty string, got {name!r}")
    elif "/" in name or "\\" in name or name in (".", ".."):
        bad("name", f"must be a plain folder name, got {name!r}")

    description = data.get("description", "")
    if not isinstance(description, str):
        bad("description", f"expected a string, got {description!r}")
        description = ""

    engine = data.get("engine", "twin")
    if engine not in ENGINES:
        bad("engine", f"expected one of {', '.join(ENGINES)}, got {engine!r}")

    flags: dict[str, bool] = {}
    for key in ("mcap", "rerun", "failures"):
        v = data.get(key, False)
        if not isinstance(v, bool):
            bad(key, f"expected true or false, got {v!r}")
            v = False
        flags[key] = v
    if engine == "evaluator":
        for key, why in (("mcap", "the evaluator writes summary.json only"),
                         ("rerun", "the evaluator writes summary.json only")):
            if flags[key]:
                bad(key, f"applies to engine = \"twin\" only ({why})")
    elif engine == "twin" and flags["failures"]:
        bad("failures", "applies to engine = \"evaluator\" only (the twin draws its own outcomes)")
    if flags["rerun"] and not flags["mcap"] and engine == "twin":
        bad("rerun", "needs mcap = true (the Rerun recording is written with the run's logs)")

    max_sim_time = data.get("max_sim_time", 1800.0)
    if not isinstance(max_sim_time, (int, float)) or isinstance(max_sim_time, bool) \
            or not math.isfinite(max_sim_time) or max_sim_time <= 0:
        bad("max_sim_time", f"expected a number of seconds > 0, got {max_sim_time!r}")
        max_sim_time = 1800.0
    elif engine == "evaluator" and "max_sim_time" in data:
        bad("max_sim_time", "applies to engine = \"twin\" only")

    # planners
    planners = data.get("planners")
    known = available_planners()
    if planners is None:
        bad("planners", "missing (a list of planner ids, see `twin planners`)")
        planners = []
    elif not isinstance(planners, list) or not planners or not all(isinstance(p, str) for p in planners):
        bad("planners", f"expected a non-empty list of planner ids, got {planners!r}")
        planners = []
    first_planner = _first_index(planners)
    for i, p in enumerate(planners):
        if p not in known:
            bad(f"planners[{i}]", f"unknown planner {p!r} (known: {', '.join(known)})")
        elif p in NOT_SWEEPABLE:
            bad(f"planners[{i}]", f"{p} {NOT_SWEEPABLE[p]}")
        elif engine == "evaluator" and getattr(load_class(p), "needs_twin", False):
            bad(f"planners[{i}]", f"{p} plans only in the twin: use engine = \"twin\"")
        if first_planner[i] != i:
            bad(f"planners[{i}]", f"duplicate planner {p!r}")

    # seeds
    seeds = data.get("seeds")
    if seeds is None:
        bad("seeds", "missing (a list of integer seeds)")
        seeds = []
    elif not isinstance(seeds, list) or not seeds or not all(_is_int(s) for s in seeds):
        bad("seeds", f"expected a non-empty list of integers, got {seeds!r}")
        seeds = []
    first_seed = _first_index(seeds)
    for i, s in enumerate(seeds):
        if not 0 <= s <= 2**63 - 1:
            bad(f"seeds[{i}]", f"must be an integer in [0, 2**63 - 1], got {s}")
        if first_seed[i] != i:
            bad(f"seeds[{i}]", f"duplicate seed {s} (also seeds[{first_seed[i]}])")

    # the grid's size, before anything is expanded
    cap = data.get("max_episodes", MAX_EPISODES) if max_episodes is None else max_episodes
    where_cap = "max_episodes" if max_episodes is None else "--max-episodes"
    if not _is_int(cap) or not 1 <= cap <= MAX_EPISODES_CEILING:
        bad(where_cap, f"expected an integer in [1, {MAX_EPISODES_CEILING}], got {cap!r}")
        raise SweepError(problems)
    size = max(len(planners), 1) * max(len(data.get("scenarios") or []) if isinstance(data.get("scenarios"), list)
                                       else 1, 1) * max(len(seeds), 1)
    grid_in = data.get("grid", {})
    if isinstance(grid_in, dict):
        for values in grid_in.values():
            if isinstance(values, list) and values:
                size *= len(values)
    if size > cap:
        # One line and nothing expanded: a grid of millions would fill the memory before the first episode.
        raise SweepError([f"{label}: grid: {size} episodes (planners x scenarios x seeds x grid axes) exceed the "
                          f"cap of {cap}; raise it with max_episodes = N in the file or "
                          "`twin experiment --max-episodes N`, or shrink the grid"])

    # scenarios
    scenarios_raw = data.get("scenarios")
    scenarios: list[tuple[str, str]] = []
    if scenarios_raw is None:
        bad("scenarios", "missing (a list of shipped scenario names or TOML paths)")
        scenarios_raw = []
    elif not isinstance(scenarios_raw, list) or not scenarios_raw or not all(isinstance(s, str)
                                                                              for s in scenarios_raw):
        bad("scenarios", f"expected a non-empty list of scenario names or paths, got {scenarios_raw!r}")
        scenarios_raw = []
    for i, ref in enumerate(scenarios_raw):
        resolved = _resolve_scenario(ref, path)
        if resolved is None:
            bad(f"scenarios[{i}]", f"no such file or shipped scenario {ref!r} (paths are relative to the sweep "
                "file; `twin scenarios` lists the shipped ones)")
            continue
        from twin.core.scenario import load

        try:
            sc = load(resolved)
        except ScenarioError as exc:
            problems.extend(exc.problems)
            continue
        if any(sc.name == n for n, _ in scenarios):
            bad(f"scenarios[{i}]", f"two scenarios with the product name {sc.name!r} (episode folders would clash)")
            continue
        scenarios.append((sc.name, resolved))

    # grid
    grid_raw = data.get("grid", {})
    grid: dict[str, tuple[Any, ...]] = {}
    if not isinstance(grid_raw, dict):
        bad("grid", f"expected a table of parameter lists, got {grid_raw!r}")
        grid_raw = {}
    for key, values in grid_raw.items():
        fld = f"grid.{key}"
        if key not in GRID_KEYS:
            bad(fld, f"unknown parameter (expected one of {', '.join(GRID_KEYS)})")
            continue
        if not isinstance(values, list) or not values:
            bad(fld, f"expected a non-empty list, got {values!r}")
            continue
        ok = True
        if key == "supervisor":
            if engine != "twin":
                bad(fld, "a supervisor needs the co-simulated twin (engine = \"twin\")")
                continue
            values = [_resolve_policy(v, path, lambda j, m, fld=fld: bad(f"{fld}[{j}]", m), j)
                      for j, v in enumerate(values)]
            if any(v is None for v in values):
                continue
        first_value = _first_index(values)
        for j, v in enumerate(values):
            msg = _check_grid_value(key, v)
            if msg is None and first_value[j] != j:
                msg = f"duplicate value {v!r}"
            if msg is not None:
                bad(f"{fld}[{j}]", msg)
                ok = False
        if ok:
            grid[key] = tuple(values)

    if problems:
        raise SweepError(problems)
    return Sweep(name=name, path=path, engine=engine, planners=tuple(planners), scenarios=tuple(scenarios),
                 seeds=tuple(seeds), grid=grid, mcap=flags["mcap"], rerun=flags["rerun"],
                 max_sim_time=float(max_sim_time), failures=flags["failures"], description=description, text=text)


def _check_grid_value(key: str, v: Any) -> str | None:
    if key == "horizon":
        if not _is_int(v) or v < 1:
            return f"expected an integer >= 1, got {v!r}"
    elif key == "predictor":
        from planner.predictor import KNOWN

        if v not in KNOWN:
            return f"unknown predictor {v!r} (known: {', '.join(KNOWN)})"
    elif key == "mode":
        if v not in MODES:
            return f"expected one of {', '.join(MODES)}, got {v!r}"
    return None


def _resolve_policy(ref: Any, sweep_path: Path, bad, j: int) -> str | None:
    """``"none"``, or a supervision policy file relative to the sweep file, made absolute and checked."""
    from twin.live.policy import PolicyError, load_policy

    if ref == "none":
        return "none"
    if not isinstance(ref, str):
        bad(j, f"expected \"none\" or a policy file, got {ref!r}")
        return None
    candidate = Path(ref)
    if not candidate.is_absolute():
        candidate = sweep_path.resolve().parent / candidate
    if not candidate.is_file():
        bad(j, f"{ref}: no such policy file")
        return None
    try:
        load_policy(candidate)
    except PolicyError as exc:
        bad(j, exc.problems[0])
        return None
    return str(candidate.resolve())


def _resolve_scenario(ref: str, sweep_path: Path) -> str | None:
    """A shipped name stays a name; a path is taken relative to the sweep file and made absolute."""
    from twin.core.scenario import SCENARIO_DIR

    candidate = Path(ref)
    if not candidate.is_absolute():
        candidate = sweep_path.resolve().parent / candidate
    if candidate.is_file():
        return str(candidate.resolve())
    if not ref.endswith(".toml") and "/" not in ref and (SCENARIO_DIR / f"{ref}.toml").is_file():
        return ref
    return None
