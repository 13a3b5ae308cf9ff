"""lookahead-v1 against rhc-v1 and greedy-v1 in the twin, on generated products (a soak, not a test).

    python benchmarks/lookahead_soak.py [--products 30] [--size 8] [--workers 2] [--out logs/bench/lookahead]
    make soak-lookahead

Each product (``twin generate`` families x seeds, ``size`` tasks) runs once per planner in the twin with no
logs. Reported per planner: mean makespan, protective stops, time in stop, decision time (the planner's
latency per round, branches included) and how many runs finished; and lookahead-v1's makespan as a ratio of
rhc-v1's, product by product. Writes ``soak.json``, ``soak.md`` and ``makespan.png``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PLANNERS = ("greedy-v1", "rhc-v1", "lookahead-v1")


def products(n: int, size: int) -> list[tuple[str, int, int]]:
    from twin.apps.generate import FAMILIES

    fams = sorted(FAMILIES)
    return [(fams[i % len(fams)], size, i // len(fams)) for i in range(n)]


def one(job: tuple[str, int, int, str]) -> dict:
    from twin.apps.generate import generate_product
    from twin.core.config import resolve
    from twin.core.orchestrator import Twin

    family, size, seed, planner = job
    sc = generate_product(family, size, seed)
    _, cfg = resolve(sc, planner=planner, logging=False, rerun=False)
    t0 = time.perf_counter()
    s = Twin(sc, cfg, run_id=f"{family}-{seed}-{planner}").run()
    lat = s["planner_latency_ms"]
    return {"product": f"{family}-n{size}-s{seed}", "planner": planner, "finished": s["finished"],
            "end_reason": s["end_reason"], "makespan_s": s["makespan_s"], "protective_stops": s["protective_stops"],
            "time_in_stop_s": s["time_in_stop_s"], "rounds": len(lat),
            "decision_ms_mean": statistics.fmean(lat) if lat else 0.0, "decision_ms_max": max(lat, default=0.0),
            "decision_s_total": sum(lat) / 1e3, "wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--products", type=int, default=30)
    ap.add_argument("--size", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "logs" / "bench" / "lookahead")
    args = ap.parse_args(argv)
    jobs = [(f, n, s, p) for f, n, s in products(args.products, args.size) for p in PLANNERS]
    rows = []
    with ProcessPoolExecutor(args.workers) as pool:
        for k, r in enumerate(pool.map(one, jobs), 1):
            rows.append(r)
            print(f"[{k}/{len(jobs)}] {r['product']} {r['planner']}: {r['makespan_s']:.1f} s, "
                  f"{r['protective_stops']} stops, decisions {r['decision_s_total']:.1f} s", flush=True)
    by = {p: [r for r in rows if r["planner"] == p] for p in PLANNERS}
    table = {}
    for p, rs in by.items():
        table[p] = {"runs": len(rs), "finished": sum(r["finished"] for r in rs),
                    "makespan_s": statistics.fmean(r["makespan_s"] for r in rs),
                    "protective_stops": statistics.fmean(r["protective_stops"] for r in rs),
                    "stops_total": sum(r["protective_stops"] for r in rs),
                    "time_in_stop_s": statistics.fmean(r["time_in_stop_s"] for r in rs),
                    "decision_ms_mean": statistics.fmean(r["decision_ms_mean"] for r in rs),
                    "decision_ms_max": max(r["decision_ms_max"] for r in rs)}
    rhc = {r["product"]: r for r in by["rhc-v1"]}
    ratios = [r["makespan_s"] / rhc[r["product"]]["makespan_s"] for r in by["lookahead-v1"]
              if rhc[r["product"]]["makespan_s"] > 0]
    summary = {"planners": table, "lookahead_over_rhc_makespan": {
        "mean_of_ratios": statistics.fmean(ratios), "ratio_of_means": table["lookahead-v1"]["makespan_s"] /
        table["rhc-v1"]["makespan_s"], "median": statistics.median(ratios)}, "runs": rows,
        "products": args.products, "size": args.size}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "soak.json").write_text(json.dumps(summary, indent=1) + "\n")
    md = ["| planner | finished | mean makespan | mean stops (total) | mean time in stop | decision mean / max |",
          "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for p, t in table.items():
        md.append(f"| {p} | {t['finished']}/{t['runs']} | {t['makespan_s']:.1f} s | {t['protective_stops']:.2f} "
                  f"({t['stops_total']}) | {t['time_in_stop_s']:.2f} s | {t['decision_ms_mean']:.0f} / "
                  f"{t['decision_ms_max']:.0f} ms |")
    lo = summary["lookahead_over_rhc_makespan"]
    md.append(f"\nlookahead-v1 / rhc-v1 makespan: ratio of means {lo['ratio_of_means']:.3f}, mean of ratios "
              f"{lo['mean_of_ratios']:.3f}, median {lo['median']:.3f}")
    (args.out / "soak.md").write_text("\n".join(md) + "\n")
    _plot(by, args.out / "makespan.png")
    print("\n".join(md))
    return 0


def _plot(by: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rhc = {r["product"]: r for r in by["rhc-v1"]}
    fig, ax = plt.subplots(figsize=(6.5, 5))
    for p, marker in (("greedy-v1", "s"), ("lookahead-v1", "o")):
        xs = [rhc[r["product"]]["makespan_s"] for r in by[p]]
        ys = [r["makespan_s"] for r in by[p]]
        ax.scatter(xs, ys, marker=marker, label=p, alpha=0.75)
    lim = max(max(r["makespan_s"] for rs in by.values() for r in rs), 1.0) * 1.05
    ax.plot([0, lim], [0, lim], color="#888888", lw=1, ls="--", label="same as rhc-v1")
    ax.plot([0, lim], [0, 0.95 * lim], color="#d62728", lw=1, ls=":", label="0.95 x rhc-v1")
    ax.set_xlim(0, lim)
    ax.set_ylim(0, lim)
    ax.set_xlabel("rhc-v1 makespan [s]")
    ax.set_ylabel("makespan [s]")
    ax.set_title("generated products in the twin: makespan against rhc-v1")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=120, bbox_inches="tight")


if __name__ == "__main__":
    sys.exit(main())
