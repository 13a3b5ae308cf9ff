"""Soak: every registered planner on generated products, in the evaluator and in the twin (not a timed test).

    python benchmarks/soak.py [--products 200] [--seeds 2] [--twin-products 30] [-j 2] [--out soak.json]
    make soak SOAK_ARGS="--products 40 --twin-products 5"

Products come from ``twin generate``'s families (cycled; sizes 5-60 in the
evaluator, 5-20 in the twin; product k uses seed 1000 + k). Per planner it
reports runs, finished / deadlock / blocked / max_sim_time (twin: runs that
reached the time limit -- with the watchdog none should), violations by kind,
SR breaches judged by the rule book (``separation``: 001 Sec. 3.2 constraint
1 with the safety range in force, 001 Eq. 1), the mean makespan as a ratio to
greedy-v1's on the same product and seed (finished pairs only) and wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from planner.registry import available_planners, load_class  # noqa: E402
from twin.apps.generate import FAMILIES  # noqa: E402

FAMILY_ORDER = sorted(FAMILIES)


def product_spec(k: int, lo: int, hi: int) -> tuple[str, int, int]:
    family = FAMILY_ORDER[k % len(FAMILY_ORDER)]
    seed = 1000 + k
    n = lo + (seed * 7919) % (hi - lo + 1)
    return family, n, seed


def _eval_job(args: tuple[str, str, int, int, int]) -> dict:
    from planner.base import NotApplicable
    from planner.check import _make
    from planner.evaluator import evaluate
    from twin.apps.generate import generate_product

    planner_id, family, n, pseed, seed = args
    product = generate_product(family, n, pseed).product
    t0 = time.perf_counter()
    try:
        planner = _make(planner_id, product, seed, None)
    except NotApplicable:
        return {"planner": planner_id, "key": f"{family}-{n}-{pseed}/{seed}", "skipped": True, "wall_s": 0.0}
    res = evaluate(product, planner, planner_id=planner_id, seed=seed, record_latency=False)
    return {"planner": planner_id, "key": f"{family}-{n}-{pseed}/{seed}", "end_reason": res.end_reason,
            "makespan_s": res.makespan_s, "violations": dict(Counter(v.kind.value for v in res.violations)),
            "wall_s": time.perf_counter() - t0}


def _twin_job(args: tuple[str, str, int, int, int]) -> dict:
    from planner.base import NotApplicable
    from twin.apps.generate import generate_product
    from twin.core.orchestrator import Twin, TwinConfig, TwinError

    planner_id, family, n, pseed, seed = args
    sc = generate_product(family, n, pseed)
    cls = load_class(planner_id)
    pcfg = cls.conformance_config(sc.product, seed) if hasattr(cls, "conformance_config") else {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            twin = Twin(sc, TwinConfig(planner=planner_id, seed=seed, planner_config=pcfg, rerun=False),
                        out_dir=Path(tmp), run_id="soak")
            s = twin.run()
        except (NotApplicable, TwinError) as exc:
            return {"planner": planner_id, "key": f"{family}-{n}-{pseed}/{seed}", "skipped": True,
                    "why": str(exc), "wall_s": 0.0}
    reason = str(s["end_reason"]).split(" ")[0]
    return {"planner": planner_id, "key": f"{family}-{n}-{pseed}/{seed}", "end_reason": reason,
            "makespan_s": s["makespan_s"], "violations": dict(s["violation_counts"]),
            "wall_s": time.perf_counter() - t0, "sim_time_s": s["sim_time_s"]}


def summarise(rows: list[dict]) -> dict[str, dict]:
    by: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by[r["planner"]].append(r)
    greedy = {r["key"]: r["makespan_s"] for r in by.get("greedy-v1", []) if r.get("end_reason") == "finished"}
    out = {}
    for pid in sorted(by):
        rs = [r for r in by[pid] if not r.get("skipped")]
        ends = Counter(r["end_reason"] for r in rs)
        kinds: Counter = Counter()
        for r in rs:
            kinds.update(r["violations"])
        ratios = [r["makespan_s"] / greedy[r["key"]] for r in rs
                  if r["end_reason"] == "finished" and greedy.get(r["key"])]
        out[pid] = {
            "runs": len(rs), "skipped": len(by[pid]) - len(rs), "finished": ends.get("finished", 0),
            "deadlock": ends.get("deadlock", 0), "blocked": ends.get("blocked", 0),
            "max_sim_time": ends.get("max_sim_time", 0), "violations": dict(kinds),
            "sr_breaches": kinds.get("separation", 0),
            "makespan_vs_greedy": round(sum(ratios) / len(ratios), 3) if ratios else None,
            "wall_s": round(sum(r["wall_s"] for r in by[pid]), 1),
            "safe": bool(getattr(load_class(pid), "keeps_separation", True)),
        }
    return out


def table(title: str, summary: dict[str, dict]) -> str:
    lines = [f"### {title}", "",
             "| planner | runs | finished | deadlock | blocked | max_sim_time | violations by kind | SR breaches "
             "(rule book) | makespan / greedy-v1 | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for pid, s in summary.items():
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(s["violations"].items())) or "none"
        mark = "" if s["safe"] else " (separation allowed)"
        lines.append(f"| {pid}{mark} | {s['runs']} | {s['finished']} | {s['deadlock']} | {s['blocked']} | "
                     f"{s['max_sim_time']} | {kinds} | {s['sr_breaches']} | {s['makespan_vs_greedy']} | {s['wall_s']} |")
    return "\n".join(lines)


def _track(results, total: int, what: str) -> list[dict]:
    """The results in order, with a progress bar on stderr (a soak takes many minutes)."""
    from rich.console import Console
    from rich.progress import track

    return list(track(results, total=total, description=what, console=Console(stderr=True), transient=True))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--products", type=int, default=200, help="generated products in the evaluator")
    ap.add_argument("--seeds", type=int, default=2, help="seeds per product in the evaluator")
    ap.add_argument("--twin-products", type=int, default=30, help="generated products in the twin (0: skip)")
    ap.add_argument("--planners", default="", help="comma-separated planner ids (default: every registered one)")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--out", type=Path, default=None, help="write rows and summaries as JSON")
    a = ap.parse_args(argv)
    planners = [p for p in a.planners.split(",") if p] or available_planners()
    if "greedy-v1" not in planners:
        planners.append("greedy-v1")  # the makespan baseline
    t0 = time.perf_counter()
    ev_jobs = [(pid, *product_spec(k, 5, 60), s) for k in range(a.products) for s in range(a.seeds) for pid in planners]
    tw_jobs = [(pid, *product_spec(k, 5, 20), 0) for k in range(a.twin_products) for pid in planners]
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
        ev_rows = _track(pool.map(_eval_job, ev_jobs, chunksize=4), len(ev_jobs), "evaluator runs")
        ev_wall = time.perf_counter() - t0
        ev_sum = summarise(ev_rows)
        print(table(f"Evaluator: {a.products} generated products x {a.seeds} seeds ({ev_wall:.0f} s)", ev_sum),
              flush=True)
        if a.out:
            a.out.write_text(json.dumps({"evaluator": ev_sum, "rows": {"evaluator": ev_rows}}, indent=1))
        tw_rows = _track(pool.map(_twin_job, tw_jobs), len(tw_jobs), "twin runs") if tw_jobs else []
    tw_sum = summarise(tw_rows) if tw_rows else {}
    if tw_rows:
        print()
        print(table(f"Twin (--no-rerun): {a.twin_products} generated products, seed 0 "
                    f"({time.perf_counter() - t0 - ev_wall:.0f} s)", tw_sum))
    if a.out:
        a.out.write_text(json.dumps({"evaluator": ev_sum, "twin": tw_sum, "rows": {"evaluator": ev_rows,
                                                                                  "twin": tw_rows}}, indent=1))
    safe_bad = [pid for pid, s in {**ev_sum}.items() if s["safe"] and (
        s["sr_breaches"] or s["violations"].get("hazardous_to_human") or s["violations"].get("rusted_to_robot"))]
    stuck = [pid for pid, s in tw_sum.items() if s["deadlock"] or s["max_sim_time"]]
    if safe_bad or stuck:
        print(f"\nshort of the bar: unsafe {safe_bad}, stuck in the twin {stuck}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
