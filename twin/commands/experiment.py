"""``twin experiment``: run a sweep file (planners x scenarios x seeds x parameters), resumably."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("experiment")
    def experiment_cmd(
        sweep_file: Path = typer.Argument(..., help="Sweep TOML file (see sweeps/)."),
        backend: str = typer.Option("local", "--backend", help="local (process pool) or ray."),
        workers: int | None = typer.Option(None, "--workers", "-j", help="Parallel episodes (default: one per "
                                              "core; with --backend ray and no --address: CPUs of the local Ray)."),
        address: str | None = typer.Option(None, "--address", help="Ray cluster to join, HOST:PORT or auto "
                                              "(default: start a local Ray)."),
        logs: Path = typer.Option(Path("logs"), "--logs", help="Root folder; the sweep writes LOGS/<name>/."),
        no_plots: bool = typer.Option(False, "--no-plots", help="Skip the KPI plots."),
        as_json: bool = typer.Option(False, "--json", help="Print a JSON report instead of the table."),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
        max_episodes: int | None = typer.Option(None, "--max-episodes", help="Refuse a grid larger than this "
                                                "(default: the file's max_episodes, else 10 000)."),
    ) -> None:
        """Run every unfinished episode of a sweep; write logs/<name>/<episode>/, results.csv/.parquet, plots."""
        from twin.errors import fail
        from twin.experiment import BackendError, load_sweep, run_sweep

        if backend not in ("local", "ray"):
            fail(f"--backend: expected local or ray, got {backend!r}")
        if workers is not None and workers < 1:
            fail(f"--workers: must be >= 1, got {workers}")
        if address is not None and backend != "ray":
            fail("--address: only with --backend ray")
        sweep = load_sweep(sweep_file, max_episodes=max_episodes)  # SweepError: one line per problem, exit 2
        try:
            report = run_sweep(sweep, logs=logs, backend=backend, workers=workers, address=address,
                               progress=not quiet and not as_json, plots=not no_plots)
        except BackendError as exc:
            fail(str(exc))
        except KeyboardInterrupt:
            # Ctrl-C or SIGTERM: finished episodes stay finished; the same command resumes the sweep.
            print(f"interrupted; run `twin experiment {sweep_file}` again to resume", file=sys.stderr)
            sys.exit(130)  # SystemExit: the CLI framework would turn an Exit code into status 0 here
        if as_json:
            print(json.dumps({"sweep": sweep.name, "folder": str(report.folder), "episodes": len(report.episodes),
                              "ran": report.ran, "skipped": report.skipped, "errors": report.errors,
                              "wall_s": report.wall_s, "files": {k: str(v) for k, v in report.files.items()}},
                             indent=2))
        else:
            _print_report(report)
        if report.errors:
            sys.exit(1)


def _print_report(report) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    df = report.table
    table = Table(title=f"sweep {report.sweep.name}: {len(report.episodes)} episodes "
                        f"({report.sweep.engine}), mean over seeds and grid points")
    for col in ("planner", "scenario", "episodes", "finished", "makespan [s]", "safety index S", "min sep [m]",
                "in stop [s]"):
        table.add_column(col, justify="left" if col in ("planner", "scenario") else "right")
    for (planner, scenario), g in df.groupby(["planner", "scenario"], sort=False):
        done = g[g["finished"]]

        def mean(col: str, digits: int, done=done) -> str:
            v = done[col].dropna()
            return f"{v.mean():.{digits}f}" if len(v) else "-"

        table.add_row(planner, scenario, str(len(g)), str(len(done)), mean("makespan_s", 2),
                      mean("safety_index", 4), mean("min_separation_m", 3), mean("time_in_stop_s", 2))
    console.print(table)
    rate = f", {report.episodes_per_min:.1f} episodes/min" if report.ran else ""
    console.print(f"ran {len(report.ran)}, skipped {len(report.skipped)} (finished before), "
                  f"failed {len(report.errors)} in {report.wall_s:.1f} s{rate}")
    for eid, err in report.errors.items():
        console.print(f"  [red]failed[/red] {eid}: {err}")
    for key in ("csv", "parquet"):
        console.print(f"  wrote {report.files[key]}")
    pngs = [p for k, p in report.files.items() if k.endswith(".png")]
    if pngs:
        console.print(f"  wrote {len(pngs)} plots in {pngs[0].parent}")
    console.print(f"  episodes in {report.folder}/ (twin compare {report.folder})")
