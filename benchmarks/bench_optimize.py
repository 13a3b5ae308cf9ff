"""Benchmark: PSO-Pareto on the 001 cover (Table 12 timing) and PSO-Pareto vs NSGA-II (Fig. 11).

Measures, in one run on this machine:

1. the cost of one ``stackelberg-v1`` episode against ``greedy-v1`` (ratio);
2. PSO-Pareto with population P and K iterations, in process and over a
   process pool (ratio: does the pool pay?);
3. the hypervolume of PSO-Pareto and NSGA-II at the same evaluation budget
   over ``--seeds`` seeds, both normalised between the ideal and nadir of the
   union of all final fronts (reference point (1.1, 1.1)).

Usage::

    .venv/bin/python benchmarks/bench_optimize.py [--population 30] [--iterations 50] [--seeds 10]
        [--workers 2] [--out logs/bench/optimize]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def _episode_ms(product, planner_id: str, reps: int) -> float:
    from planner.evaluator import evaluate
    from planner.registry import load_class

    cls = load_class(planner_id)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            p = cls()
            p.reset(product, {"seed": 0})
            evaluate(product, p, record_latency=False)
        best = min(best, (time.perf_counter() - t0) / reps * 1e3)
    return float(best)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cover16")
    ap.add_argument("--population", type=int, default=30)
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="logs/bench/optimize")
    args = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rich.progress import Progress

    from planner.optim.nsga import nsga2
    from planner.optim.objective import WeightObjective
    from planner.optim.pareto import HV_REF, Normaliser
    from planner.optim.pso_pareto import pso_pareto
    from twin.core.scenario import load

    product = load(args.scenario).product
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    P, K = args.population, args.iterations
    budget = P * (K + 1)
    result: dict = {"scenario": args.scenario, "population": P, "iterations": K, "budget": budget}

    result["episode_ms"] = {pid: _episode_ms(product, pid, 40) for pid in ("greedy-v1", "stackelberg-v1")}
    result["episode_ratio_vs_greedy"] = result["episode_ms"]["stackelberg-v1"] / result["episode_ms"]["greedy-v1"]

    timing = {}
    for workers in (1, args.workers):
        with WeightObjective(product, workers=workers) as obj:
            t0 = time.perf_counter()
            res = pso_pareto(obj, population=P, iterations=K, seed=0)
            timing[workers] = time.perf_counter() - t0
            if workers == 1:
                serial_front = res.archive.f
    result["pso_seconds"] = {str(k): v for k, v in timing.items()}
    result["pool_speedup"] = timing[1] / timing[args.workers]
    result["paper_seconds_pop30"] = 612.6

    fronts: dict[str, list[np.ndarray]] = {"PSO-Pareto": [], "NSGA-II": []}
    secs: dict[str, list[float]] = {"PSO-Pareto": [], "NSGA-II": []}
    best_workers = args.workers if result["pool_speedup"] > 1.05 else 1
    with Progress() as progress, WeightObjective(product, workers=best_workers) as obj:
        bar = progress.add_task("PSO-Pareto vs NSGA-II", total=2 * args.seeds)
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            fronts["PSO-Pareto"].append(pso_pareto(obj, population=P, iterations=K, seed=seed).archive.f)
            secs["PSO-Pareto"].append(time.perf_counter() - t0)
            progress.advance(bar)
            t0 = time.perf_counter()
            fronts["NSGA-II"].append(nsga2(obj, population=P, evaluations=budget, seed=seed).archive.f)
            secs["NSGA-II"].append(time.perf_counter() - t0)
            progress.advance(bar)
    norm = Normaliser.fit(np.vstack([f for fs in fronts.values() for f in fs if len(f)]))
    hv = {k: [norm.hv(f) for f in fs] for k, fs in fronts.items()}
    result["hv"] = hv
    result["hv_mean"] = {k: float(np.mean(v)) for k, v in hv.items()}
    result["hv_std"] = {k: float(np.std(v)) for k, v in hv.items()}
    result["pso_wins"] = int(sum(a > b for a, b in zip(hv["PSO-Pareto"], hv["NSGA-II"], strict=True)))
    result["seconds_mean"] = {k: float(np.mean(v)) for k, v in secs.items()}
    result["normalisation"] = {"lo": norm.lo, "hi": norm.hi, "ref": [HV_REF, HV_REF]}
    result["hv_pso_seed0_serial"] = norm.hv(serial_front)
    result["paper_hv_pop30"] = 0.38213
    (out / "bench_optimize.json").write_text(json.dumps(result, indent=2))

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.boxplot([hv["PSO-Pareto"], hv["NSGA-II"]], tick_labels=["PSO-Pareto", "NSGA-II"])
    ax.set_ylabel("hypervolume (normalised T, S; ref (1.1, 1.1))")
    ax.set_title(f"{args.scenario}: {args.seeds} seeds, {budget} evaluations each")
    fig.tight_layout()
    fig.savefig(out / "hv_pso_vs_nsga2.png", dpi=120)
    print(json.dumps({k: v for k, v in result.items() if k not in ("hv",)}, indent=2))


if __name__ == "__main__":
    raise SystemExit(main())
