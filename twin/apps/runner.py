"""Resolve a run's configuration, run the twin with a progress bar, print the KPI table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

REPO_LOGS = Path("logs")


def parse_params(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs; VALUE is read as JSON where it parses (numbers, true, lists), else as text."""
    from twin.errors import fail

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            fail(f"--param {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def resolve_config(scenario: str, *, emulator_timeout=None, watchdog_s=None, failure_cap=None, **options):
    """``twin.core.config.resolve`` for the command line (a bad option: one line, exit 2, as ConfigError is a
    UsageError); the CLI's own names for the liveness and emulator options map onto TwinConfig fields."""
    from twin.core.config import resolve

    extra = {k: v for k, v in (("emulator_timeout_s", emulator_timeout), ("watchdog_s", watchdog_s),
                               ("failure_cap", failure_cap)) if v is not None}
    return resolve(scenario, **options, **extra)




def run_twin(scenario: str, *, out=None, quiet=False, overwrite=False, live=None, **kw) -> dict[str, Any]:
    """Run the twin into its run folder (see twin/core/runfolder.py for the contract)."""
    from twin.core.components.human import HumanFMUError
    from twin.core.orchestrator import EmulatorUnavailable, Twin, TwinError
    from twin.core.runfolder import DiskFull, RunFolder, safe_name, signals_held, sigterm_as_interrupt
    from twin.errors import fail

    console = Console(stderr=True)
    sc, cfg = resolve_config(scenario, **kw)
    run_id = safe_name(f"{sc.name}-{cfg.planner}-s{cfg.seed}")
    out_dir = Path(out) if out else REPO_LOGS / run_id
    from planner.plan_file import PlanError

    # SIGTERM reads as Ctrl-C from the first instant: an interrupt before the run starts leaves no folder
    # (and any earlier run as it was); one after it leaves the run's files, closed, with a summary.
    with sigterm_as_interrupt(), RunFolder(out_dir, overwrite=overwrite) as folder:
        try:
            twin = Twin(sc, cfg, out_dir=folder.tmp, run_id=run_id)
        except EmulatorUnavailable:
            raise
        except TwinError as exc:
            fail(f"{sc.path}: {exc}")
        except (PlanError, HumanFMUError) as exc:  # HumanFMUError: no FMU (`twin fmu build` says how)
            fail(str(exc))
        server = _serve(twin, live, console) if live is not None else None
        try:
            if quiet:
                summary = twin.run()
            else:
                with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                              TextColumn("{task.fields[status]}"), TimeElapsedColumn(), console=console,
                              transient=False) as bar:
                    job = bar.add_task(f"{sc.name} / {cfg.planner}", total=100.0, status="")

                    def progress(t: float, estimate: float) -> None:
                        bar.update(job, completed=min(99.0, 100.0 * t / estimate), status=f"sim {t:6.1f} s")

                    summary = twin.run(progress)
                    bar.update(job, completed=100.0, status=f"sim {summary['sim_time_s']:.1f} s")
        except DiskFull as exc:
            with signals_held():
                folder.commit()
            raise DiskFull(f"{out_dir}: {exc}") from None
        finally:
            if server is not None:
                server.stop()
            with signals_held():
                if not folder.committed and any(folder.tmp.iterdir()):
                    folder.commit()  # finished, interrupted or failed: the summary says which
    print_summary(summary, out_dir)
    if summary["interrupted"]:
        import typer

        raise typer.Exit(130)  # the logs are closed and readable; the shell still learns it was cut short
    if not summary["finished"]:
        import sys

        import typer

        # Deadlock, blocked tasks or the time limit: exit 3 with one line, the logs stay closed and readable.
        n = len(sc.product.tasks)
        print(f"twin: {out_dir}: run ended unfinished: {summary['end_reason']} "
              f"({summary['tasks_done']} of {n} tasks done)", file=sys.stderr)
        raise typer.Exit(3)
    return summary


def _serve(twin, live, console):
    """``--live``: the Foxglove WebSocket server (and the Rerun gRPC server) for this run."""
    from twin.errors import fail
    from twin.live import start

    try:
        server = start(twin, live)
    except Exception as exc:  # noqa: BLE001 - a taken port or a bad address is the user's input
        fail(f"--bind {live.bind} --port {live.port}: cannot serve: {exc}")
    console.print(f"live: ws://{live.bind}:{server.port} (Foxglove WebSocket; open it in Foxglove or Lichtblick)",
                  highlight=False, soft_wrap=True)
    if twin.supervisor.rerun_serve:
        host, port = twin.supervisor.rerun_serve
        console.print(f"live: rerun --connect rerun+http://{host}:{port}/proxy (Rerun viewer)", highlight=False,
                      soft_wrap=True)
    return server


def print_summary(s: dict[str, Any], out_dir: Path) -> None:
    console = Console()
    table = Table(title=f"{s['scenario']} / {s['planner']} / seed {s['seed']}")
    table.add_column("KPI")
    table.add_column("value", justify="right")
    rows = [
        ("makespan", f"{s['makespan_s']:.2f} s"),
        ("safety index S (001 Eq. 12)", f"{s['safety_index']:.4f}"),
        ("tasks done / failed attempts", f"{s['tasks_done']} / {s['tasks_failed']}"),
        ("min separation", f"{s['min_separation_m']:.3f} m" if s["min_separation_m"] is not None else "-"),
        ("protective stops", str(s["protective_stops"])),
        ("time in stop", f"{s['time_in_stop_s']:.2f} s"),
        ("unsafe assignments", str(s["unsafe_assignments"])),
        ("violations", str(len(s["violations"]))),
        ("idle human / robot", f"{s['idle_time_s']['human']:.1f} / {s['idle_time_s']['robot']:.1f} s"),
        ("hand path", f"{s['hand_path_length_m']:.3f} m"),
        ("real-time factor", f"{s['rtf']:.1f}x" if s["rtf"] else "-"),
        ("interrupted", str(s["interrupted"])),
    ]
    errs = [e["error_m"] for e in s["prediction_error_m"] if e["error_m"] is not None]
    if errs:
        rows.insert(4, ("mean prediction error", f"{sum(errs) / len(errs):.3f} m over {len(errs)} stand-bys"))
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
    for name in ("run.mcap", "run.rrd", "summary.json", "can.log"):
        p = out_dir / name
        if p.exists():
            console.print(f"  wrote {p}")
    if s["end_reason"] != "finished":
        console.print(f"[yellow]run ended: {s['end_reason']}[/yellow]")
    if (out_dir / "run.mcap").exists():
        console.print(f"review it: twin review {out_dir}    watch it: twin view {out_dir}")


def load_summary(run_dir: Path) -> dict[str, Any]:
    return json.loads((Path(run_dir) / "summary.json").read_text())
