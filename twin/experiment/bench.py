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
                engine: str = "twin") -> dict[str, Any]:
    """Run the same sweep with 1 and 2 workers; episodes per minute for each and their ratio."""
    out: dict[str, Any] = {"engine": engine, "scenario": "screws3", "planners": list(planners), "seeds": seeds}
    with tempfile.TemporaryDirectory() as tmp:
        sweep_file = Path(tmp) / "bench.toml"
        sweep_file.write_text("")
        data = {"name": "bench", "engine": engine, "planners": list(planners), "scenarios": [str(TINY)],
                "seeds": list(range(seeds))}
        sweep = from_dict(data, str(sweep_file), sweep_file)
        for workers in (1, 2):
            rep = run_sweep(sweep, logs=Path(tmp) / f"w{workers}", workers=workers, progress=False, plots=False)
            if rep.errors:
                raise RuntimeError(f"bench sweep: {len(rep.errors)} episodes failed: {next(iter(rep.errors.values()))}")
            out[f"episodes_{workers}"] = len(rep.ran)
            out[f"wall_s_{workers}"] = rep.wall_s
            out[f"episodes_per_min_{workers}"] = rep.episodes_per_min
    out["speedup_2_over_1"] = out["episodes_per_min_2"] / out["episodes_per_min_1"]
    return out
