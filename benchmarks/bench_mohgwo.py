"""MOHGWO vs NSGA-II on 002's model at an equal evaluation budget; exact front; the paper's plan.

    python -m benchmarks.bench_mohgwo [--scenario control_box] [--seeds 10] [--population 25]
                                      [--iterations 40] [--out logs/bench_mohgwo] [--json]

For each mode (``selective``: 002 Eq. 7, any feasible non-empty plan;
``complete``: plans that reach the product's goal, the round-loop default)
and each seed, MOHGWO (``planner.mohgwo``) and pymoo's NSGA-II are given the
same number of plan evaluations, ``population * (iterations + 1)``. NSGA-II
works on a random-key form of the same four-vector encoding -- keys ``[0, 1)``
for the sequence (argsort), execution (``> 0.5``) and robot (``> 0.5``) -- and
its points go through the same repairing decoder, so both search the same
feasible set with the same objectives. Hypervolume is pymoo's HV indicator in
3-D, on (-f1, f2, f3) normalised by the exact front's ideal and nadir points,
reference point 1.1 in each axis. The exact front is enumerated by dynamic
programming over (tasks done, last worker) for up to 16 open tasks; above
that the union of every run's front is the reference. Writes ``report.md``,
``results.json`` and ``hv.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from functools import cache
from pathlib import Path

import numpy as np

from planner.mohgwo.encoding import decode
from planner.mohgwo.model import Model, build
from planner.mohgwo.optimizer import Budget, dominates, optimise
from twin.core.scenario import load

EXACT_MAX_TASKS = 16
PAPER_PRINTED = [("1", "robot"), ("2", "human"), ("4", "robot"), ("9", "human"), ("12", "human"), ("13", "human")]
PAPER_READ = [("1", "robot"), ("2", "human"), ("4", "robot"), ("10", "human"), ("12", "human"), ("13", "human")]


def _nd(points) -> list[tuple[float, float, float]]:
    pts = sorted({tuple(round(x, 9) for x in p) for p in points})
    return [p for p in pts if not any(dominates(q, p) for q in pts)]


def exact_front(model: Model) -> list[tuple[float, float, float]]:
    """Every non-dominated (-f1, f2, f3) of the model, by DP over (done set, last worker)."""
    m = model.m

    def addable(j: int, done: frozenset[int]) -> bool:
        return (j not in done and not (model.excl[j] & done) and all(p in done for p in model.pred_and[j])
                and (not model.pred_or[j] or any(p in done for p in model.pred_or[j])))

    @cache
    def suffix(done: frozenset[int], last: str | None) -> tuple[tuple[float, float, float], ...]:
        nxt = [j for j in range(m) if addable(j, done)]
        out: list[tuple[float, float, float]] = []
        if (model.selective and done) or not nxt:
            out.append((0.0, 0.0, 0.0))
        for j in nxt:
            for w in ("robot", "human"):
                if (w == "robot" and not model.robot_ok(j)) or (w == "human" and not model.human_ok(j)):
                    continue
                c = model.c_r[j] if w == "robot" else model.c_h[j] + model.q_h[j]
                t = (model.t_r[j] if w == "robot" else model.t_h[j]) + (model.t_c if last not in (None, w) else 0.0)
                for a, b, d in suffix(done | {j}, w):
                    out.append((a - model.value[j], b + c, d + t))
        return tuple(_nd(out))

    return list(suffix(frozenset(), None))


def run_mohgwo(model: Model, budget: Budget, seed: int) -> tuple[list[tuple[float, float, float]], float]:
    t0 = time.perf_counter()
    wolves = optimise(model, budget, seed)
    return _nd(w.minimised for w in wolves), time.perf_counter() - t0


def run_nsga2(model: Model, budget: Budget, seed: int) -> tuple[list[tuple[float, float, float]], float]:
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import ElementwiseProblem
    from pymoo.optimize import minimize

    m = model.m

    class Problem(ElementwiseProblem):
        def __init__(self) -> None:
            super().__init__(n_var=3 * m, n_obj=3, xl=0.0, xu=1.0)

        def _evaluate(self, x, out, *args, **kwargs) -> None:
            w = decode(model, np.argsort(x[:m], kind="stable"), x[m:2 * m] > 0.5, x[2 * m:] > 0.5)
            out["F"] = list(w.minimised)

    t0 = time.perf_counter()
    res = minimize(Problem(), NSGA2(pop_size=budget.population), ("n_eval", budget.evaluations), seed=seed,
                   verbose=False)
    elapsed = time.perf_counter() - t0
    return _nd(map(tuple, np.atleast_2d(res.F))), elapsed


def hypervolume(points, ideal: np.ndarray, nadir: np.ndarray) -> float:
    from pymoo.indicators.hv import HV

    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    z = (np.asarray(points, dtype=float) - ideal) / span
    return float(HV(ref_point=np.full(3, 1.1))(z))


def plan_point(model: Model, plan) -> tuple[list[str], tuple[float, float, float] | None]:
    if any(t not in model.ids for t, _ in plan):
        return ["task not in the model"], None
    seq = [(model.ids.index(t), w) for t, w in plan]
    f1, f2, f3 = model.objectives(seq)
    return model.violations(seq), (-f1, f2, f3)


def bench(scenario: str, seeds: int, budget: Budget) -> dict:
    product = load(scenario).product
    out: dict = {"scenario": scenario, "seeds": seeds, "budget": {
        "population": budget.population, "iterations": budget.iterations, "archive": budget.archive,
        "evaluations": budget.evaluations}, "modes": {}}
    for mode in ("selective", "complete"):
        model = build(product, selective=(mode == "selective"))
        runs: dict[str, list] = {"mohgwo": [], "nsga2": []}
        found: dict[str, set] = {"mohgwo": set(), "nsga2": set()}
        for s in range(seeds):
            for name, fn in (("mohgwo", run_mohgwo), ("nsga2", run_nsga2)):
                pts, dt = fn(model, budget, s)
                found[name] |= set(pts)
                runs[name].append((s, pts, dt))
        t0 = time.perf_counter()
        if model.m <= EXACT_MAX_TASKS:
            exact, reference = exact_front(model), "exact"
        else:  # too many orderings to enumerate: the best points either algorithm found stand in
            exact, reference = _nd(found["mohgwo"] | found["nsga2"]), "union of all runs"
        t_exact = time.perf_counter() - t0
        ef = np.array(exact)
        ideal, nadir = ef.min(axis=0), ef.max(axis=0)
        rows: dict[str, list] = {"mohgwo": [], "nsga2": []}
        for name, lst in runs.items():
            for s, pts, dt in lst:
                rows[name].append({"seed": s, "hv": hypervolume(pts, ideal, nadir), "seconds": dt,
                                   "front_size": len(pts), "exact_hits": len(set(pts) & set(exact))})
        summary = {}
        for name, r in rows.items():
            hv = [x["hv"] for x in r]
            sec = [x["seconds"] for x in r]
            summary[name] = {"hv_mean": statistics.fmean(hv), "hv_std": statistics.pstdev(hv), "hv_min": min(hv),
                             "hv_max": max(hv), "seconds_mean": statistics.fmean(sec),
                             "seconds_std": statistics.pstdev(sec),
                             "front_size_mean": statistics.fmean(x["front_size"] for x in r),
                             "exact_share_mean": statistics.fmean(x["exact_hits"] / len(exact) for x in r)}
        paper = {}
        for label, plan in (("printed", PAPER_PRINTED), ("read", PAPER_READ)):
            viol, pt = plan_point(model, plan)
            paper[label] = {
                "plan": "-".join(f"{t}{w[0].upper()}" for t, w in plan), "violations": viol,
                "objectives": None if pt is None else {"profit": -pt[0], "cost": pt[1], "time": pt[2]},
                "on_exact_front": pt is not None and not viol and tuple(round(x, 9) for x in pt) in set(exact),
                "found_by_mohgwo": pt is not None and tuple(round(x, 9) for x in pt) in found["mohgwo"],
                "seeds_with_it": 0 if pt is None or viol else sum(
                    1 for _, pts, _ in runs["mohgwo"] if tuple(round(x, 9) for x in pt) in set(pts)),
                "dominated_by": [] if pt is None or viol else [
                    {"profit": -q[0], "cost": q[1], "time": q[2]} for q in exact if dominates(q, pt)][:3],
            }
        out["modes"][mode] = {"reference": reference, "exact_front_size": len(exact), "exact_seconds": t_exact,
                              "hv_exact": hypervolume(exact, ideal, nadir), "runs": rows, "summary": summary,
                              "paper_plan": paper}
    return out


def report_md(res: dict) -> str:
    b = res["budget"]
    lines = [f"# MOHGWO vs NSGA-II on {res['scenario']} (002 model)", "",
             f"Equal budget: population {b['population']}, {b['iterations']} iterations = {b['evaluations']} plan "
             f"evaluations per run; {res['seeds']} seeds (0..{res['seeds'] - 1}); MOHGWO archive {b['archive']}.",
             "HV: pymoo HV in 3-D on (-f1, f2, f3) normalised by the exact front's ideal/nadir, reference 1.1.", "",
             "Command: `python -m benchmarks.bench_mohgwo --scenario {} --seeds {} --population {} --iterations {}`"
             .format(res["scenario"], res["seeds"], b["population"], b["iterations"]), ""]
    for mode, r in res["modes"].items():
        lines += [f"## {mode} plans", "",
                  f"Reference front ({r['reference']}): {r['exact_front_size']} points "
                  f"({r['exact_seconds']:.2f} s), HV {r['hv_exact']:.4f}.", "",
                  "| algorithm | HV mean | HV std | HV min..max | HV / exact | share of exact front found | "
                  "front size | s per run |", "|---|---|---|---|---|---|---|---|"]
        for name, s in r["summary"].items():
            lines.append(f"| {name} | {s['hv_mean']:.4f} | {s['hv_std']:.4f} | {s['hv_min']:.4f}..{s['hv_max']:.4f} | "
                         f"{s['hv_mean'] / r['hv_exact']:.3f} | {s['exact_share_mean']:.2f} | "
                         f"{s['front_size_mean']:.1f} | {s['seconds_mean']:.3f} ± {s['seconds_std']:.3f} |")
        if res["scenario"] != "control_box":
            lines.append("")
            continue
        lines += ["", "Paper's plan (002 Sec. IV):", ""]
        for label, p in r["paper_plan"].items():
            what = "as printed" if label == "printed" else "as read against Table III (task 9 -> 10)"
            if p["violations"]:
                lines.append(f"- {what} `{p['plan']}`: infeasible in our graph: {'; '.join(p['violations'])}.")
            else:
                o = p["objectives"]
                lines.append(f"- {what} `{p['plan']}`: profit {o['profit']:.2f}, cost {o['cost']:.2f}, "
                             f"time {o['time']:.2f}; on the exact front: {'yes' if p['on_exact_front'] else 'no'}; "
                             f"found by MOHGWO in {p['seeds_with_it']}/{res['seeds']} seeds"
                             + ("" if p["on_exact_front"] else f"; dominated by {p['dominated_by']}") + ".")
        lines.append("")
    if res["scenario"] != "control_box":
        return "\n".join(lines)
    lines += ["## Why the printed plan is not on the front", "",
              "002 prints the chosen plan as 1-2-4-9-12-13 and describes task 9 as \"disassemble the cover and fan "
              "of the Raspberry Pi\", but Table III names task 9 \"Recycle camera\" and task 12 \"Remove camera "
              "after Raspberry Pi cover\": read against the table the printed plan removes the camera twice, which "
              "the exclusive matrix forbids (9 and 12 are alternatives). The description matches Table III task 10 "
              "(\"Remove the Raspberry Pi cover\", with its fan), so we check 1R-2H-4R-10H-12H-13H as the paper's "
              "plan. It leaves task 7 (split the GPS from the plate) and 14 (fan off its cover) undone, so it is a "
              "selective plan (Eq. 7); it cannot be a *complete* plan, whose goal requires every task that is not an "
              "excluded alternative.", ""]
    return "\n".join(lines)


def hv_png(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(res["modes"]), figsize=(5 * len(res["modes"]), 4))
    for ax, (mode, r) in zip(np.atleast_1d(axes), res["modes"].items(), strict=True):
        data = [[x["hv"] for x in r["runs"][n]] for n in ("mohgwo", "nsga2")]
        ax.boxplot(data, tick_labels=["MOHGWO", "NSGA-II"])
        ax.axhline(r["hv_exact"], color="tab:green", ls="--", label="exact front")
        ax.set_title(f"{res['scenario']}: {mode} plans")
        ax.set_ylabel("hypervolume (normalised)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="control_box")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--population", type=int, default=Budget().population)
    ap.add_argument("--iterations", type=int, default=Budget().iterations)
    ap.add_argument("--out", type=Path, default=Path("logs") / "bench_mohgwo")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from rich.progress import Progress

    budget = Budget(population=a.population, iterations=a.iterations)
    with Progress(transient=True) as progress:
        progress.add_task(f"MOHGWO vs NSGA-II, {a.seeds} seeds x 2 modes", total=None)
        res = bench(a.scenario, a.seeds, budget)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "results.json").write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
    (a.out / "report.md").write_text(report_md(res), encoding="utf-8")
    hv_png(res, a.out / "hv.png")
    if a.json:
        print(json.dumps({m: r["summary"] for m, r in res["modes"].items()}, indent=2))
    else:
        print(report_md(res))
        print(f"wrote {a.out / 'report.md'}, {a.out / 'results.json'}, {a.out / 'hv.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
