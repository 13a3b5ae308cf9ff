"""Kinematic evaluator speed: whole episodes per second, per planner and scenario.

    python -m twin.perf.evaluator [--repeat N] [--json]

The episodes of one product share what the evaluator memoises on the product (the rule book's answers per
cell state, the safety index per timeline, ``planner.rules.tables``), as a weight search's episodes do: the
figures are those of a warm process, the first episode pays for the tables.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from planner.evaluator import evaluate
from planner.registry import make
from twin.core.scenario import load


def time_episode(scenario: str = "hdd", planner_id: str = "greedy-v1", repeat: int = 500) -> dict:
    product = load(scenario).product
    times = []
    for i in range(repeat):
        planner = make(planner_id, product, {"seed": i})
        t0 = time.perf_counter()
        evaluate(product, planner, planner_id=planner_id, seed=i, record_latency=False)
        times.append(time.perf_counter() - t0)
    times.sort()
    return {
        "scenario": scenario,
        "planner": planner_id,
        "episodes": repeat,
        "median_ms": statistics.median(times) * 1e3,
        "p90_ms": times[int(0.9 * (len(times) - 1))] * 1e3,
        "episodes_per_s": 1.0 / statistics.median(times),
    }


def bench_evaluator(repeat: int = 300) -> dict:
    return {
        "hdd_greedy": time_episode("hdd", "greedy-v1", repeat),
        "toybox_greedy": time_episode("toybox", "greedy-v1", repeat),
        "hdd_random": time_episode("hdd", "random-v1", repeat),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=500)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = bench_evaluator(args.repeat)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    for name, r in res.items():
        print(f"{name:16s} median {r['median_ms']:.3f} ms  p90 {r['p90_ms']:.3f} ms  "
              f"{r['episodes_per_s']:.0f} episodes/s")


if __name__ == "__main__":
    main()
