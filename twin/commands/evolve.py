"""``twin evolve``: the self-evolving loop of 003 (fdsp-v1) over many products.

Runs K episodes in the fast evaluator with hidden failures drawn from the
scenario's ``chance_of_failure`` (optionally overridden with ``--cof``), and
writes into ``--out``: per-episode failures (``failures.csv``,
``episodes.json``), the confidence evolution of chosen components
(``confidence.png``, 003 Figs. 4-5 style), failures per episode
(``failures.png``), the steady-state compressed matrices
(``steady_state.csv``, 003 Tables 3, 5, 7-9), the recommended sequences of
003 Sec. 5.2 (``recommended.json``), the outer-loop state file
(``state.json``) and ``report.md``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import typer


def _parse_cof(items: list[str], ids: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    from twin.errors import fail

    out: dict[str, tuple[float, float]] = {}
    for item in items:
        tid, sep, rng = item.partition("=")
        lo_s, sep2, hi_s = rng.partition(",")
        if not sep or not sep2:
            fail(f"--cof {item!r}: expected TASK=LOW,HIGH (e.g. F2=0.12,0.20)")
        if tid not in ids:
            fail(f"--cof {item!r}: unknown task {tid!r} (tasks: {', '.join(ids)})")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            fail(f"--cof {item!r}: LOW and HIGH must be numbers")
        if not 0.0 <= lo <= hi <= 1.0:
            fail(f"--cof {item!r}: expected 0 <= LOW <= HIGH <= 1")
        out[tid] = (lo, hi)
    return out


def _parse_track(items: list[str], ids: tuple[str, ...], dirs: tuple[str | None, ...]) -> list[tuple[int, int]]:
    from twin.errors import fail

    out = []
    for item in items:
        tid, _, d = item.partition(":")
        if tid not in ids:
            fail(f"--track {item!r}: unknown task {tid!r}")
        if d == "" and dirs == (None,):
            out.append((ids.index(tid), 0))
            continue
        if d not in dirs:
            fail(f"--track {item!r}: unknown direction {d!r} (directions: {', '.join(str(x) for x in dirs)})")
        out.append((ids.index(tid), dirs.index(d)))
    return out


def _default_track(planner, product) -> list[tuple[int, int]]:
    """The two riskiest components (highest CoF), in the direction the steady state removes them."""
    m = planner.model
    planned = {t: d for t, d in planner.recommended()["planned"]["sequence"]}
    ranked = sorted(range(len(product.tasks)), key=lambda i: (-sum(product.tasks[i].chance_of_failure or (0, 0)), i))
    out = []
    for i in ranked[:2]:
        d = planned.get(m.ids[i])
        out.append((i, m.directions.index(d) if d in m.directions else 0))
    return out


def write_outputs(out: Path, scenario: str, product, planner, records: list[dict[str, Any]],
                  track: list[tuple[int, int]], args: dict[str, Any]) -> dict[str, Any]:
    """Write the files listed in the module docstring; return the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    m = planner.model
    out.mkdir(parents=True, exist_ok=True)
    with (out / "failures.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["episode", "failures", "robot_attempts", "human_tasks", "makespan_s", "failed_tasks", "sequence"])
        for r in records:
            w.writerow([r["episode"], r["failures"], r["robot_attempts"], r["human_tasks"], r["makespan_s"],
                        " ".join(r["failed_tasks"]), " ".join(f"{t}:{d}:{wk}" for t, d, wk in r["sequence"])])
    (out / "episodes.json").write_text(json.dumps(
        [{k: v for k, v in r.items() if k != "confidence"} for r in records], indent=1))
    planner.save_state(out / "state.json")
    rec = planner.recommended()
    (out / "recommended.json").write_text(json.dumps(rec, indent=2))
    F, U = planner.steady_state()
    labels = [str(d) for d in m.directions]
    with (out / "steady_state.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["component", "cof"] + [f"F {d}" for d in labels] + [f"U {d}" for d in labels])
        for i, t in enumerate(product.tasks):
            cof = t.chance_of_failure
            w.writerow([t.id, f"{cof[0]:.2f}-{cof[1]:.2f}" if cof else ""] + [f"{x:.3f}" for x in F[i]]
                       + [f"{x:.3f}" for x in U[i]])

    # 003 Figs. 4-5: confidence of a component in one direction over the cycles.
    eps = [r["episode"] for r in records]
    fig, axes = plt.subplots(len(track), 1, figsize=(7, 2.6 * len(track)), squeeze=False)
    for ax, (i, d) in zip(axes[:, 0], track, strict=False):
        ys = [r["confidence"][i][d] for r in records]
        ax.plot(eps, ys, lw=1.2)
        fails = [e for e, r in zip(eps, records, strict=False) if m.ids[i] in r["failed_tasks"]]
        ax.plot(fails, [ys[e - 1] for e in fails], "rv", ms=4, label="episode with a failure of this part")
        cof = product.tasks[i].chance_of_failure
        ax.set_title(f"{m.ids[i]} {labels[d]}  (CoF {cof[0]:.0%}-{cof[1]:.0%})" if cof else f"{m.ids[i]} {labels[d]}")
        ax.set_ylabel("confidence U")
        ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("cycle (episode)")
    fig.tight_layout()
    fig.savefig(out / "confidence.png", dpi=110)
    plt.close(fig)

    fails = np.array([r["failures"] for r in records], dtype=float)
    win = max(1, min(10, len(fails)))
    ma = np.convolve(fails, np.ones(win) / win, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.bar(eps, fails, color="0.75", label="failures")
    ax.plot(eps[win - 1:], ma, "k-", label=f"{win}-episode mean")
    ax.set_xlabel("episode")
    ax.set_ylabel("robot removal failures")
    ax.set_title(f"{scenario}: failures per episode")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "failures.png", dpi=110)
    plt.close(fig)

    n = len(records)
    q = max(1, n // 5)
    lat = [x for r in records for x in r["replan_ms"]]
    summary = {
        "scenario": scenario,
        "episodes": n,
        "seed": args["seed"],
        "failures_total": int(fails.sum()),
        "failures_first_fifth_mean": float(fails[:q].mean()),
        "failures_last_fifth_mean": float(fails[-q:].mean()),
        "human_tasks_last_fifth_mean": float(np.mean([r["human_tasks"] for r in records[-q:]])),
        "replan_ms_mean": float(np.mean(lat)) if lat else 0.0,
        "replan_ms_p95": float(np.percentile(lat, 95)) if lat else 0.0,
        "layers": [[m.ids[i] for i in layer] for layer in m.layers],
        "recommended": rec,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _report(out, summary, product, planner, args, F, U, labels)
    return summary


def _seq(seq) -> str:
    return " ".join(f"{t}:{d}" if d else str(t) for t, d in seq)


def _report(out: Path, s: dict[str, Any], product, planner, args, F, U, labels) -> None:
    lines = [f"# twin evolve: {s['scenario']} (fdsp-v1, 003)", "",
             f"Command: `twin evolve --scenario {args['scenario']} --episodes {s['episodes']} --seed {s['seed']}"
             + "".join(f" --cof {c}" for c in args.get("cof", [])) + "`", "",
             "Layered candidate set (003 Sec. 4.1): {" + " | ".join(", ".join(x) for x in s["layers"]) + "}", "",
             "| | failures / episode |", "|---|---|",
             f"| first fifth | {s['failures_first_fifth_mean']:.2f} |",
             f"| last fifth | {s['failures_last_fifth_mean']:.2f} |",
             f"| total | {s['failures_total']} |", "",
             f"Re-planning time: mean {s['replan_ms_mean']:.3f} ms, p95 {s['replan_ms_p95']:.3f} ms per decision "
             "(003 Table 10: 19-184 ms).", "",
             "## Recommended sequences (003 Sec. 5.2)", ""]
    for key, val in s["recommended"].items():
        extra = f" (seen {val['count']}x)" if "count" in val else ""
        lines.append(f"- **{key}**{extra}: {_seq(val['sequence'])}")
    lines += ["", "## Steady-state compressed matrices (003 Tables 3, 5, 7-9)", "",
              "| part | CoF | " + " | ".join(f"F {d}" for d in labels) + " | " + " | ".join(f"U {d}" for d in labels)
              + " |", "|" + "---|" * (2 + 2 * len(labels))]
    for i, t in enumerate(product.tasks):
        cof = t.chance_of_failure
        lines.append(f"| {t.id} | {f'{cof[0]:.0%}-{cof[1]:.0%}' if cof else '-'} | "
                     + " | ".join(f"{x:.2f}" for x in F[i]) + " | " + " | ".join(f"{x:.3f}" for x in U[i]) + " |")
    lines += ["", "![confidence](confidence.png)", "", "![failures](failures.png)", ""]
    (out / "report.md").write_text("\n".join(lines))


def register(app: typer.Typer) -> None:
    @app.command("evolve")
    def evolve_cmd(
        scenario: str = typer.Option(..., "--scenario", "-s", help="Shipped scenario name or TOML file."),
        episodes: int = typer.Option(100, "--episodes", "-k", help="Number of products (episodes) to disassemble."),
        seed: int = typer.Option(0, "--seed", help="Random seed (planner Monte Carlo and hidden failures)."),
        out: Path | None = typer.Option(None, "--out", help="Output folder (default logs/evolve/<scenario>)."),
        cof: list[str] = typer.Option([], "--cof", help="Override a hidden CoF range: TASK=LOW,HIGH (repeatable)."),
        track: list[str] = typer.Option([], "--track", help="Component:direction to plot, e.g. C1:x- (repeatable)."),
        state: Path | None = typer.Option(None, "--state",
                                             help="State file to start from (if it exists) and update."),
        handover_after: int = typer.Option(0, "--handover-after",
                                           help="Hand a task to the human after N robot failures (0 = off)."),
        handover_rate: float | None = typer.Option(None, "--handover-rate",
                                                      help="Hand over tasks whose learned failure rate exceeds R."),
        penalty_cost: float = typer.Option(0.1, "--penalty-cost", help="003 Sec. 4.3 penalty cost."),
        layer_weight: float | None = typer.Option(
            None, "--layer-weight",
            help="Cross layers: any removable part may go, each later layer adds W to its score "
                 "(003 Tables 4, 6); default strict layers (Sec. 4.1)."),
        as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    ) -> None:
        """Run fdsp-v1's dual loop (003) over K products with hidden failures; write plots and the state."""
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from planner.fdsp import FDSPPlanner, StateFileError, evolve, load_state, with_chance_of_failure
        from twin.core.options import seed as check_seed
        from twin.core.scenario import load
        from twin.errors import fail

        check_seed(seed)
        if episodes < 1:
            fail(f"--episodes: must be >= 1, got {episodes}")
        if handover_after < 0:
            fail(f"--handover-after: must be >= 0, got {handover_after}")
        if handover_rate is not None and not 0.0 <= handover_rate <= 1.0:
            fail(f"--handover-rate: must be in [0, 1], got {handover_rate}")
        if penalty_cost < 0:
            fail(f"--penalty-cost: must be >= 0, got {penalty_cost}")
        sc = load(scenario)
        product = with_chance_of_failure(sc.product, _parse_cof(cof, sc.product.ids))
        from twin.core.runfolder import safe_name

        out_dir = out or Path("logs") / "evolve" / safe_name(sc.name)
        config: dict[str, Any] = {"penalty_cost": penalty_cost, "handover_after": handover_after or None,
                                  "handover_rate": handover_rate}
        if layer_weight is not None:
            if layer_weight < 0:
                fail(f"--layer-weight: must be >= 0, got {layer_weight}")
            config.update(strict_layers=False, layer_weight=layer_weight)
        planner = FDSPPlanner()
        planner.reset(product, {"seed": seed})
        if state is not None and state.exists():
            try:
                planner.learned = load_state(state, product, planner.model)
            except StateFileError as exc:
                fail(str(exc))
        tracked = _parse_track(track, product.ids, planner.model.directions) if track else None
        with Progress(TextColumn("evolve {task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeRemainingColumn(), console=Console(stderr=True), transient=as_json) as bar:
            job = bar.add_task(sc.name, total=episodes)
            planner, records = evolve(product, episodes, seed, config, planner=planner,
                                      on_episode=lambda r: bar.advance(job))
        if state is not None:
            planner.save_state(state)
        args = {"scenario": scenario, "seed": seed, "cof": cof}
        summary = write_outputs(out_dir, sc.name, product, planner, records,
                                tracked or _default_track(planner, product), args)
        if as_json:
            print(json.dumps(summary, indent=2))
            return
        print(f"{sc.name}: {episodes} episodes, failures/episode first fifth "
              f"{summary['failures_first_fifth_mean']:.2f} -> last fifth {summary['failures_last_fifth_mean']:.2f}; "
              f"re-plan {summary['replan_ms_mean']:.3f} ms mean")
        print("recommended (planned): " + _seq(summary["recommended"]["planned"]["sequence"]))
        print(f"wrote {out_dir}/ (report.md, failures.csv, episodes.json, confidence.png, failures.png, "
              "steady_state.csv, recommended.json, state.json)")
