"""Sweep throughput for ``twin bench --all``: episodes per minute with 1 and 2 local workers.

The sweep is a small co-simulated one (the three-screw test product, every
episode a full twin run with the in-process screwdriver), run twice into
fresh temporary folders; each figure is the whole sweep's wall time,
process-pool start-up included, because that is what a user waits for.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from twin.experiment.runner import run_sweep
from twin.experiment.sweep import from_dict

TINY = Path(__file__).resolve().parents[2] / "sweeps" / "scenarios" / "screws3.toml"


def bench_sweep(planners: tuple[str, ...] = ("greedy-v1", "random-v1", "rhc-v1"), seeds: int = 4,
                engine: str = "twin", abba: bool = True, lockstep: bool = True) -> dict[str, Any]:
    """Run the same sweep with 1 and 2 workers; episodes per minute for each and their ratio.

    With ``abba`` the runs go 1, 2, 2, 1 workers and each figure is the mean
    of its two runs, so a load that drifts linearly during the benchmark (a
    shared machine) weighs on both figures alike.
    """
    out: dict[str, Any] = {"engine": engine, "scenario": "screws3", "planners": list(planners), "seeds": seeds,
                           "order": [1, 2, 2, 1] if abba else [1, 2]}
    walls: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        sweep_file = Path(tmp) / "bench.toml"
        sweep_file.write_text("")
        data = {"name": "bench", "engine": engine, "planners": list(planners), "scenarios": [str(TINY)],
                "seeds": list(range(seeds))}
        sweep = from_dict(data, str(sweep_file), sweep_file)
        for i, workers in enumerate(out["order"]):
            rep = run_sweep(sweep, logs=Path(tmp) / f"run{i}", workers=workers, progress=False, plots=False)
            if rep.errors:
                raise RuntimeError(f"bench sweep: {len(rep.errors)} episodes failed: {next(iter(rep.errors.values()))}")
            out[f"episodes_{workers}"] = len(rep.ran)
            walls[workers].append(rep.wall_s)
        if lockstep and engine == "twin":
            import os

            old = os.environ.get("HRC_TWIN_LOCKSTEP")
            os.environ["HRC_TWIN_LOCKSTEP"] = "1"
            try:
                rep = run_sweep(sweep, logs=Path(tmp) / "lockstep", workers=1, progress=False, plots=False)
            finally:
                if old is None:
                    os.environ.pop("HRC_TWIN_LOCKSTEP", None)
                else:
                    os.environ["HRC_TWIN_LOCKSTEP"] = old
            out["wall_s_1_lockstep"] = rep.wall_s
            out["episodes_per_min_1_lockstep"] = 60.0 * len(rep.ran) / rep.wall_s
    for workers, w in walls.items():
        out[f"wall_s_{workers}"] = sum(w) / len(w)
        out[f"episodes_per_min_{workers}"] = 60.0 * out[f"episodes_{workers}"] / out[f"wall_s_{workers}"]
    out["speedup_2_over_1"] = out["episodes_per_min_2"] / out["episodes_per_min_1"]
    if "episodes_per_min_1_lockstep" in out:
        out["speedup_1_over_lockstep"] = out["episodes_per_min_1"] / out["episodes_per_min_1_lockstep"]
    # What two processes can gain on this machine right now (shared cores, CPU quotas): the same pool on a
    # pure CPU loop. The sweep's scaling efficiency is its speedup over this one.
    out["control_speedup_2_over_1"] = _control_speedup()
    out["scaling_efficiency"] = out["speedup_2_over_1"] / out["control_speedup_2_over_1"]
    return out


def _burn(n: int) -> float:
    x = 0
    for i in range(n):
        x += i * i
    return float(x)


def _control_speedup(n: int = 4_000_000, jobs: int = 4) -> float:
    import multiprocessing as mp
    import time

    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [1] * 2)  # workers started before timing
        t0 = time.perf_counter()
        for _ in range(jobs):
            _burn(n)
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        pool.map(_burn, [n] * jobs)
        parallel = time.perf_counter() - t0
    return serial / parallel
