"""Event-driven master against the lock-step reference on every shipped scenario (not a timed test).

    python benchmarks/equivalence.py [--planners greedy-v1,rhc-v1] [--scenarios all] [--out equivalence.json]
    make equivalence

Per scenario and planner it runs the twin twice without logs (``--lockstep`` and the default event-driven
master) and reports whether the assignments, their order, workers and outcomes agree, the makespan
difference (%), the min-separation difference (mm), protective stops of both, the decision times, and the
wall time of each (their ratio is the speed-up on this machine, in this run).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _run(scenario: str, planner: str, lockstep: bool) -> tuple[dict, float]:
    from twin.core.config import resolve
    from twin.core.orchestrator import Twin

    sc, cfg = resolve(scenario, planner=planner, lockstep=lockstep, logging=False, rerun=False)
    t0 = time.perf_counter()
    s = Twin(sc, cfg, run_id=f"{scenario}-{planner}").run()
    return s, time.perf_counter() - t0


def compare(scenario: str, planner: str) -> dict:
    lock, w_lock = _run(scenario, planner, True)
    event, w_event = _run(scenario, planner, False)

    def plan(s: dict) -> list:
        return [(a["task"], a["worker"], a["outcome"]) for a in s["assignments"]]

    mk_l, mk_e = lock["makespan_s"], event["makespan_s"]
    return {
        "scenario": scenario, "planner": planner,
        "finished": [lock["finished"], event["finished"]],
        "same_plan": plan(lock) == plan(event),
        "same_round_times": [r["t_s"] for r in lock["rounds"]] == [r["t_s"] for r in event["rounds"]],
        "makespan_s": [mk_l, mk_e],
        "makespan_diff_pct": 100.0 * abs(mk_e - mk_l) / mk_l if mk_l else 0.0,
        "min_sep_diff_mm": 1000.0 * abs(event["min_separation_m"] - lock["min_separation_m"]),
        "protective_stops": [lock["protective_stops"], event["protective_stops"]],
        "wall_s": [w_lock, w_event],
        "speedup": w_lock / w_event if w_event > 0 else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default="greedy-v1,rhc-v1")
    ap.add_argument("--scenarios", default="all", help="comma-separated shipped names, or all")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    from twin.core.scenario import shipped_names

    names = shipped_names() if args.scenarios == "all" else args.scenarios.split(",")
    rows = []
    print("| scenario | planner | same plan | same round times | makespan lock / event (s) | diff % "
          "| min sep diff mm | stops lock / event | wall lock / event (s) | speed-up |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        for planner in args.planners.split(","):
            r = compare(name, planner)
            rows.append(r)
            print(f"| {name} | {planner} | {'yes' if r['same_plan'] else 'NO'} | "
                  f"{'yes' if r['same_round_times'] else 'NO'} | {r['makespan_s'][0]:.2f} / {r['makespan_s'][1]:.2f} "
                  f"| {r['makespan_diff_pct']:.3f} | {r['min_sep_diff_mm']:.2f} | "
                  f"{r['protective_stops'][0]} / {r['protective_stops'][1]} | "
                  f"{r['wall_s'][0]:.1f} / {r['wall_s'][1]:.1f} | {r['speedup']:.2f}x |", flush=True)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=2))
    bad = [r for r in rows if not (r["same_plan"] and r["makespan_diff_pct"] <= 1.0 and r["min_sep_diff_mm"] <= 5.0
                                   and r["protective_stops"][0] == r["protective_stops"][1])]
    print(f"{len(rows) - len(bad)} of {len(rows)} pairs equivalent")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
