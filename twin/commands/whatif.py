"""``twin whatif``: replay a recorded run to a round and branch it with another decision (twin.apps.whatif)."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("whatif")
    def whatif_cmd(
        run: Path = typer.Argument(..., help="Run folder (or its run.mcap) written by `twin run`."),
        at_round: int | None = typer.Option(None, "--at-round", help="Fork before this planning round."),
        at_time: float | None = typer.Option(None, "--at-time",
                                             help="Fork before the first round at or after T simulated seconds."),
        assign: list[str] = typer.Option([], "--assign",
                                         help="TASK=human|robot: the fork round's decision for that worker "
                                              "(repeat for both workers); the planner decides the rest."),
        planner: str | None = typer.Option(None, "--planner", "-p", help="The branch decides with this planner."),
        param: list[str] = typer.Option([], "--param", "-P", help="KEY=VALUE for the branch's --planner."),
        out: Path = typer.Option(..., "--out", help="Report folder (report.md/.html/.json, gantt.png, branch/)."),
        no_rerun: bool = typer.Option(False, "--no-rerun", help="The branch writes no run.rrd."),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    ) -> None:
        """Fork a recorded run at a round, branch it with other decisions, run both to the end, compare."""
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
        from rich.table import Table

        from twin.apps.runner import parse_params
        from twin.apps.whatif import _rows, execute, prepare

        console = Console(stderr=True)
        req = prepare(run, out, at_round=at_round, at_time=at_time, assign=assign, planner=planner,
                      params=parse_params(param), rerun=not no_rerun)
        if quiet:
            report = execute(req)
        else:
            with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[status]}"),
                          TimeElapsedColumn(), console=console) as bar:
                job = bar.add_task("what-if: baseline, then branch", total=200.0, status="")
                state = {"offset": 0.0, "last": 0.0}

                def progress(t: float, estimate: float) -> None:
                    frac = min(0.99, t / estimate) * 100.0
                    if frac + 1.0 < state["last"]:  # the branch starts over from the fork
                        state["offset"] = 100.0
                    state["last"] = frac
                    bar.update(job, completed=state["offset"] + frac, status=f"sim {t:6.1f} s")

                report = execute(req, progress)
                bar.update(job, completed=200.0)
        table = Table(title=f"what-if: fork before round {report['fork']['round']} (t = {report['fork']['t_s']:g} s)")
        for col in ("KPI", "baseline", "branch", "branch - baseline"):
            table.add_column(col, justify="left" if col == "KPI" else "right")
        for row in _rows(report):
            table.add_row(*row)
        Console().print(table)
        for name in ("report.md", "report.html", "report.json", "gantt.png"):
            print(f"  wrote {out / name}")
        print(f"  branch run: {report['branch_run']} (twin review / twin view)")
        branch = report["branch"]
        if not branch["finished"]:
            import sys

            print(f"twin: {out}: the branch ended unfinished: {branch['end_reason']}", file=sys.stderr)
            raise typer.Exit(3)
