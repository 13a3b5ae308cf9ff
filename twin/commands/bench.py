"""``twin bench``: performance table with ratios against baselines measured in the same run."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("bench")
    def bench_cmd(
        all_figures: bool = typer.Option(False, "--all", help="Every room's figures, not only the twin's."),
        as_json: bool = typer.Option(False, "--json", help="Print the JSON instead of the table."),
        out: Path | None = typer.Option(Path("logs/bench/bench.json"), "--out", help="Where to write the JSON."),
        scenario: str = typer.Option("hdd", "--scenario", help="Scenario for the real-time factor."),
        planner: str = typer.Option("greedy-v1", "--planner", "-p", help="Planner of the timed twin runs."),
        no_lockstep: bool = typer.Option(False, "--no-lockstep", help="Skip the lock-step reference runs."),
    ) -> None:
        """Real-time factor with/without logging vs bare mj_step, FMU round trip (--all: every figure)."""
        from rich.console import Console
        from rich.table import Table

        from twin.perf.bench import run_bench, table_rows, to_json

        err = Console(stderr=True)
        with err.status("benchmarking") as status:
            res = run_bench(all_figures, progress=lambda msg: status.update(f"benchmarking: {msg}"),
                            scenario=scenario, planner=planner, lockstep=not no_lockstep)
        text = to_json(res)
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text)
        if as_json:
            print(text)
            return
        table = Table(title=f"twin bench ({res['machine']['cpus']} CPUs, Python {res['machine']['python']})")
        table.add_column("figure")
        table.add_column("value", justify="right")
        table.add_column("ratio to baseline", justify="right")
        for row in table_rows(res):
            table.add_row(*row)
        Console().print(table)
        if out is not None:
            Console().print(f"wrote {out}")
