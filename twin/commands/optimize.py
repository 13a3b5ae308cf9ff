"""``twin optimize``: PSO-Pareto weights for a game planner (001 Sec. 4.2), report beside the paper."""

from __future__ import annotations

import typer

WEIGHTED_PLANNERS = ("stackelberg-v1", "nongame-v1")

# 001 Table 9 (T, S), Table 11, Table 12 (population 30) and the Fig. 11 claim, for the report.
PAPER_FRONT = [(85.7, 0.527), (88.0, 0.495), (88.4, 0.47), (89.8, 0.466), (90.3, 0.451), (91.7, 0.443),
               (97.4, 0.442)]
PAPER_TABLE11 = {"with": {"ok": 100.0, "t_min": 85.7, "t_avg": 95.4, "s_min": 0.41, "s_avg": 0.47},
                 "without": {"ok": 62.1, "t_min": 91.6, "t_avg": 101.5, "s_min": 0.46, "s_avg": 0.54}}
PAPER_POP30 = {"hv": 0.38213, "time_s": 612.6}


def register(app: typer.Typer) -> None:
    @app.command("optimize")
    def optimize_cmd(
        scenario: str = typer.Option(..., "--scenario", "-s", help="Shipped scenario name or TOML file."),
        planner: str = typer.Option("stackelberg-v1", "--planner", "-p", help="stackelberg-v1 or nongame-v1."),
        population: int = typer.Option(30, "--population", help="Particles (001 Table 12: 30)."),
        iterations: int = typer.Option(50, "--iterations", help="PSO iterations."),
        seed: int = typer.Option(0, "--seed", help="Random seed."),
        report: str = typer.Option("", "--report", help="Report directory (default logs/optimize/<scenario>-<planner>-s<seed>)."),
        workers: int = typer.Option(1, "--workers", help="Processes for the evaluations (1 = in process)."),
        runs: int = typer.Option(200, "--runs", help="Episodes with/without optimised weights (001 Table 11)."),
        compare: bool = typer.Option(True, "--compare/--no-compare", help="Also run NSGA-II at an equal budget."),
    ) -> None:
        """Optimise the utility weights for T and S with PSO-Pareto; write the front, plots and a report."""
        from pathlib import Path

        from twin.core.options import seed as check_seed
        from twin.core.scenario import load
        from twin.errors import fail

        check_seed(seed)
        if planner not in WEIGHTED_PLANNERS:
            fail(f"--planner: must be one of {', '.join(WEIGHTED_PLANNERS)} (planners with utility weights), "
                 f"got {planner!r}")
        if population < 2:
            fail(f"--population: must be >= 2, got {population}")
        if iterations < 1:
            fail(f"--iterations: must be >= 1, got {iterations}")
        if workers < 1:
            fail(f"--workers: must be >= 1, got {workers}")
        if runs < 0:
            fail(f"--runs: must be >= 0, got {runs}")
        sc = load(scenario)
        from twin.core.runfolder import safe_name

        out = Path(report) if report else Path("logs") / "optimize" / safe_name(f"{sc.name}-{planner}-s{seed}")
        if out.exists() and not out.is_dir():
            fail(f"--report: {out} exists and is not a directory")
        from planner.base import NotApplicable

        try:
            summary = run_optimize(sc, planner, population=population, iterations=iterations, seed=seed, out=out,
                                   workers=workers, runs=runs, compare=compare)
        except NotApplicable as exc:
            fail(f"{sc.name}: {planner} not applicable: {exc}")
        from twin.apps.show import console

        console.print(f"Pareto set: {summary['front_size']} solutions, T {summary['t_range'][0]:.1f}-"
                      f"{summary['t_range'][1]:.1f} s, S {summary['s_range'][0]:.3f}-{summary['s_range'][1]:.3f}; "
                      f"HV {summary['hv_pso']:.4f}; {summary['evaluations']} evaluations in "
                      f"{summary['elapsed_s']:.1f} s")
        console.print(f"report: {out / 'report.md'}")


# --- the work (heavy imports inside) ---------------------------------------------------

def _pareto_rows(x, f) -> list[dict]:
    import numpy as np

    from planner.optim.objective import split

    order = np.argsort(f[:, 0], kind="stable")
    return [{**split(x[i]), "T_s": float(f[i, 0]), "S": float(f[i, 1])} for i in order]


def _episodes(product, planner_id: str, weights, seed: int, config=None) -> dict:
    """001 Table 11: run each weight vector once; acceptable = finished without a separation violation."""
    import numpy as np

    from planner.optim.objective import evaluate_weights

    outs = [evaluate_weights(product, planner_id, w, seed, config) for w in weights]
    ok = [o for o in outs if o.feasible]
    t = np.array([o.makespan_s for o in ok]) if ok else np.array([np.nan])
    s = np.array([o.safety_index for o in ok]) if ok else np.array([np.nan])
    return {"runs": len(outs), "ok_pct": 100.0 * len(ok) / max(1, len(outs)), "t_min": float(np.min(t)),
            "t_avg": float(np.mean(t)), "s_min": float(np.min(s)), "s_avg": float(np.mean(s))}


def run_optimize(sc, planner_id: str, *, population: int, iterations: int, seed: int, out, workers: int = 1,
                 runs: int = 200, compare: bool = True) -> dict:
    """PSO-Pareto (and NSGA-II at the same budget); writes pareto.json/csv, front.png, hv.png, report.md."""
    import csv
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from rich.progress import Progress

    from planner.optim.nsga import nsga2
    from planner.optim.objective import WeightObjective, to_simplices
    from planner.optim.pareto import HV_REF, Normaliser
    from planner.optim.pso_pareto import pso_pareto, random_positions
    from planner.registry import load_class

    product = sc.product
    load_class(planner_id)().reset(product, {})  # NotApplicable surfaces before any work
    out.mkdir(parents=True, exist_ok=True)
    budget = population * (iterations + 1)
    with Progress(transient=True) as progress, WeightObjective(product, planner_id, seed=seed,
                                                                 workers=workers) as objective:
        bar = progress.add_task(f"PSO-Pareto {sc.name}", total=budget)
        pso = pso_pareto(objective, population=population, iterations=iterations, seed=seed,
                         callback=lambda snap: progress.update(bar, completed=snap.evaluations))
        nsga = None
        if compare:
            bar2 = progress.add_task(f"NSGA-II {sc.name}", total=budget)
            nsga = nsga2(objective, population=population, evaluations=budget, seed=seed,
                         callback=lambda snap: progress.update(bar2, completed=snap.evaluations))
    if len(pso.archive) == 0:
        from twin.errors import fail

        fail(f"{sc.name}: no feasible weights found in {budget} evaluations")
    # HV scale: ideal and nadir of the union of the final fronts, reference point (1.1, 1.1).
    norm = Normaliser.fit(np.vstack([pso.archive.f] + ([nsga.archive.f] if nsga and len(nsga.archive) else [])))
    hv_pso = norm.hv(pso.archive.f)
    hv_nsga = norm.hv(nsga.archive.f) if nsga else None

    rows = _pareto_rows(pso.archive.x, pso.archive.f)
    meta = {"scenario": sc.name, "planner": planner_id, "seed": seed, "population": population,
            "iterations": iterations, "evaluations": pso.evaluations, "elapsed_s": pso.elapsed_s,
            "hv": hv_pso, "hv_nsga2": hv_nsga, "normalisation": {"lo": norm.lo, "hi": norm.hi, "ref": [HV_REF, HV_REF]},
            "workers": workers}
    (out / "pareto.json").write_text(json.dumps({"meta": meta, "pareto": rows}, indent=2))
    with open(out / "pareto.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["w_h1", "w_h2", "w_h3", "w_h4", "w_c1", "w_c2", "w_c3", "T_s", "S"])
        for r in rows:
            w.writerow([f"{v:.4f}" for v in r["w_h"] + r["w_c"]] + [f"{r['T_s']:.3f}", f"{r['S']:.4f}"])

    # Front picture.
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    feas = pso.all_f[np.all(np.isfinite(pso.all_f), axis=1)]
    ax.scatter(feas[:, 0], feas[:, 1], s=6, c="0.75", label="PSO-Pareto evaluations")
    if nsga is not None:
        ax.scatter(nsga.archive.f[:, 0], nsga.archive.f[:, 1], s=22, marker="x", c="tab:blue", label="NSGA-II front")
    pf = pso.archive.f[np.argsort(pso.archive.f[:, 0])]
    ax.plot(pf[:, 0], pf[:, 1], "o-", c="tab:red", ms=4, label="PSO-Pareto front")
    if sc.name == "cover16":
        pp = np.array(PAPER_FRONT)
        ax.plot(pp[:, 0], pp[:, 1], "s--", c="k", ms=4, mfc="none", label="001 Table 9")
    ax.set_xlabel("T: makespan [s]")
    ax.set_ylabel("S: safety index (001 Eq. 12)")
    ax.set_title(f"{sc.name} / {planner_id}: Pareto front (pop {population}, {iterations} it.)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "front.png", dpi=120)
    plt.close(fig)

    # HV versus time.
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for res, label in ((pso, "PSO-Pareto"), (nsga, "NSGA-II")):
        if res is None:
            continue
        ax.plot([h.elapsed_s for h in res.history], [norm.hv(h.front) for h in res.history], label=label)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("hypervolume (normalised T, S; ref (1.1, 1.1))")
    ax.set_title(f"{sc.name}: hypervolume versus time")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "hv.png", dpi=120)
    plt.close(fig)

    # 001 Table 10-11: episodes with and without optimised weights.
    table11 = None
    if runs > 0:
        rng = np.random.default_rng(seed + 7919)
        # 001 Table 11 "with optimisation": the near-optimal solutions of Table 9, not the front's long tail.
        from planner.optim.pareto import near_optimal

        near = pso.archive.x[near_optimal(pso.archive.f)]
        picks = near[rng.integers(len(near), size=runs)]
        table11 = {
            "with": _episodes(product, planner_id, picks, seed),
            "without": _episodes(product, planner_id, to_simplices(random_positions(rng, runs)), seed),
        }
        if planner_id == "stackelberg-v1":
            table11["nongame_with"] = _episodes(product, "nongame-v1", picks, seed)
    summary = {**meta, "front_size": len(rows), "t_range": [float(pf[0, 0]), float(pf[-1, 0])],
               "s_range": [float(pso.archive.f[:, 1].min()), float(pso.archive.f[:, 1].max())],
               "hv_pso": hv_pso, "table11": table11}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "report.md").write_text(_report(sc.name, planner_id, summary, rows, nsga))
    return summary


def _fmt(v, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def _report(name: str, planner_id: str, s: dict, rows: list[dict], nsga) -> str:
    lines = [f"# PSO-Pareto weights for `{planner_id}` on `{name}`", "",
             f"Population {s['population']}, {s['iterations']} iterations, seed {s['seed']}, "
             f"{s['evaluations']} evaluations in {s['elapsed_s']:.2f} s ({s['workers']} worker process(es)). "
             "Objectives T and S (001 Eq. 12) from the fast kinematic evaluator; infeasible runs (unfinished "
             "or a separation violation) never enter the front.", "",
             "## Pareto set (001 Table 9)", "",
             "| # | w_h1 | w_h2 | w_h3 | w_h4 | w_c1 | w_c2 | w_c3 | T [s] | S |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for i, r in enumerate(rows, 1):
        lines.append(f"| {i} | " + " | ".join(f"{v:.3f}" for v in r["w_h"] + r["w_c"])
                     + f" | {r['T_s']:.1f} | {r['S']:.3f} |")
    lines += ["", "| | ours | 001 Table 9 (cover16) |", "|---|---|---|",
              f"| T range [s] | {s['t_range'][0]:.1f}-{s['t_range'][1]:.1f} | 85.7-97.4 |",
              f"| S range | {s['s_range'][0]:.3f}-{s['s_range'][1]:.3f} | 0.442-0.527 |", ""]
    t11 = s.get("table11")
    if t11:
        w, wo = t11["with"], t11["without"]
        p = PAPER_TABLE11
        lines += [f"## With and without optimised weights (001 Table 11), {w['runs']} runs each", "",
                  "With: weights drawn from the near-optimal part of our Pareto set (T within Table 9's span, 97.4 / 85.7, "
                  "of the smallest T); without: weights drawn uniformly on the simplices. "
                  "Acceptable = finished with no separation violation.", "",
                  "| | ours with | paper with | ours without | paper without |", "|---|---|---|---|---|",
                  f"| acceptable [%] | {w['ok_pct']:.1f} | {p['with']['ok']} | {wo['ok_pct']:.1f} | {p['without']['ok']} |",
                  f"| smallest T [s] | {_fmt(w['t_min'])} | {p['with']['t_min']} | {_fmt(wo['t_min'])} | {p['without']['t_min']} |",
                  f"| average T [s] | {_fmt(w['t_avg'])} | {p['with']['t_avg']} | {_fmt(wo['t_avg'])} | {p['without']['t_avg']} |",
                  f"| smallest S | {_fmt(w['s_min'], '.3f')} | {p['with']['s_min']} | {_fmt(wo['s_min'], '.3f')} | {p['without']['s_min']} |",
                  f"| average S | {_fmt(w['s_avg'], '.3f')} | {p['with']['s_avg']} | {_fmt(wo['s_avg'], '.3f')} | {p['without']['s_avg']} |",
                  ""]
        ng = t11.get("nongame_with")
        if ng:
            lines += ["## Game versus non-game with the same weights (001 Table 10)", "",
                      "| | T min [s] | S min | acceptable [%] |", "|---|---|---|---|",
                      f"| stackelberg-v1 (ours) | {_fmt(w['t_min'])} | {_fmt(w['s_min'], '.3f')} | {w['ok_pct']:.1f} |",
                      f"| nongame-v1 (ours) | {_fmt(ng['t_min'])} | {_fmt(ng['s_min'], '.3f')} | {ng['ok_pct']:.1f} |",
                      "| game (paper) | 85.7 | 0.41 | - |", "| non-game (paper) | 89.6 | 0.42 | - |", ""]
    norm = s["normalisation"]
    lines += ["## Run time and hypervolume (001 Table 12, Fig. 11)", "",
              f"HV: T and S min-max normalised between the ideal and nadir points of the union of the final "
              f"fronts "
              f"(T {norm['lo'][0]:.1f}-{norm['hi'][0]:.1f} s, S {norm['lo'][1]:.3f}-{norm['hi'][1]:.3f}), "
              "reference point (1.1, 1.1). The paper says only that T and S were normalised, so its HV values "
              "are not on a scale we can reproduce; compare the ratios, not the absolute numbers.", "",
              "| | ours | 001 (population 30) |", "|---|---|---|",
              f"| run time [s] | {s['elapsed_s']:.2f} | {PAPER_POP30['time_s']} |",
              f"| HV PSO-Pareto | {s['hv']:.4f} | {PAPER_POP30['hv']} |",
              f"| HV NSGA-II, same budget | {_fmt(s['hv_nsga2'], '.4f')} | lower (Fig. 11) |", "",
              "![front](front.png)", "", "![hv](hv.png)", ""]
    return "\n".join(lines)
