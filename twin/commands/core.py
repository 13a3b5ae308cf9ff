"""``twin scenarios``, ``twin validate``, ``twin plan``, ``twin planners``: the light commands of the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from twin.apps.show import print_evaluation
from twin.errors import fail

console = Console()

# Listed first in ``twin --help`` (twin.cli registers this module before the others).
ORDER = 0


def register(app: typer.Typer) -> None:
    @app.command("scenarios")
    def scenarios_cmd(as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table.")) -> None:
        """List the shipped scenarios with task counts."""
        from twin.core.scenario import load, shipped_names

        rows = []
        for name in shipped_names():
            sc = load(name)
            p = sc.product
            rows.append({
                "name": name,
                "tasks": len(p.tasks),
                "screws": sum(t.kind == "screw" for t in p.tasks),
                "parts": sum(t.kind == "part" for t in p.tasks),
                "hazardous": sum(t.hazardous for t in p.tasks),
                "rusted": sum(t.rusted for t in p.tasks),
                "mode": p.cell.mode,
                "description": p.description,
            })
        if as_json:
            print(json.dumps(rows, indent=2))
            return
        table = Table(title="shipped scenarios")
        for col in ("name", "tasks", "screws", "parts", "hazardous", "rusted", "mode", "description"):
            table.add_column(col)
        for r in rows:
            table.add_row(*(str(r[c]) for c in ("name", "tasks", "screws", "parts", "hazardous", "rusted", "mode",
                                                "description")))
        console.print(table)


    @app.command("validate")
    def validate_cmd(files: list[Path] = typer.Argument(..., help="Scenario TOML files.")) -> None:
        """Check scenario files; one line per problem, exit 2 on any."""
        from twin.core.cell.checks import check_operator_reach
        from twin.core.scenario import ScenarioError, load_many

        scs = load_many([str(f) for f in files])
        problems = [p for sc in scs for p in check_operator_reach(sc)]
        if problems:
            raise ScenarioError(problems)
        for sc in scs:
            console.print(f"{sc.path}: ok ({len(sc.product.tasks)} tasks)")


    def _load_scenario(name: str):
        from twin.core.scenario import load

        return load(name)


    @app.command("plan")
    def plan_cmd(
        scenario: str = typer.Option(..., "--scenario", "-s", help="Shipped scenario name or TOML file."),
        planner: str = typer.Option("greedy-v1", "--planner", "-p", help="Planner id (see `twin planners`)."),
        seed: int = typer.Option(0, "--seed", help="Random seed."),
        predictor: str | None = typer.Option(None, "--predictor", help="Human predictor id: none, rule-v1, cnn-v1."),
        horizon: int | None = typer.Option(None, "--horizon", help="Receding horizon N (rhc-v1)."),
        failures: bool = typer.Option(False, "--failures/--no-failures",
                                      help="Draw robot failures from the scenario's chance_of_failure."),
        as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
        pick: str | None = typer.Option(None, "--pick",
                                        help="Front-producing planners: plan K of the front, a plan by content "
                                             "(e.g. 1R-2H-4R-10H-12H-13H), or a rule: expert (default), balanced."),
        prefer: str | None = typer.Option(None, "--prefer",
                                             help="Front-producing planners: pick by weights, e.g. profit=1,cost=1,time=1."),
        out: Path | None = typer.Option(None, "--out", help="Front-producing planners: write front PNG/JSON and plan.json here."),
    ) -> None:
        """Run a planner in the fast kinematic evaluator; print the sequence, T and S."""
        from planner.evaluator import run_planner
        from planner.registry import load_class
        from twin.core import options

        options.seed(seed)
        if predictor is not None:
            options.predictor(predictor)
        if horizon is not None:
            options.horizon(horizon)
        options.planner_id(planner)
        sc = _load_scenario(scenario)
        config: dict = {}
        if predictor is not None:
            config["predictor"] = predictor
        if horizon is not None:
            config["horizon"] = horizon
        if getattr(load_class(planner), "produces_front", False):
            from twin.apps.front import plan_front

            plan_front(sc, planner, seed=seed, config=config, pick=pick, prefer=prefer, out=out, as_json=as_json,
                       failures=failures)
            return
        if pick is not None or prefer is not None or out is not None:
            fail(f"--pick/--prefer/--out: planner {planner!r} does not produce a Pareto front")
        res = run_planner(sc.product, planner, seed=seed, config=config, failures=failures)
        if as_json:
            out = res.to_json()
            out["scenario"] = sc.name
            print(json.dumps(out, indent=2))
            return
        print_evaluation(sc.product, res, f"{sc.name} / {planner} / seed {seed}")


    @app.command("planners")
    def planners_cmd(as_json: bool = typer.Option(False, "--json", help="Ids with their configuration keys (-P).")) \
            -> None:
        """List registered planner ids (with --json: each one's -P keys, type, range, default)."""
        from planner.config_keys import keys_json, keys_of
        from planner.registry import available_planners, load_class

        if not as_json:
            for pid in available_planners():
                print(pid)
            return
        rows = []
        for pid in available_planners():
            cls = load_class(pid)
            rows.append({"id": pid, "keys": keys_json(keys_of(cls)), "doc": (cls.__doc__ or "").strip().split("\n")[0]})
        print(json.dumps(rows, indent=2))
