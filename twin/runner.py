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
    from twin.cli import fail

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


def resolve_config(scenario: str, *, planner=None, plan=None, predictor=None, seed=None, mode=None, horizon=None,
                   params=None, bus="virtual", channel=None, external_emulator=False, logging=True, rerun=True,
                   max_sim_time=1800.0):
    from twin.cli import fail
    from twin.orchestrator import TwinConfig
    from twin.scenario import load

    sc = load(scenario)
    planner_config: dict[str, Any] = dict(params or {})
    planner_id = planner or sc.run.planner
    if plan is not None:
        if not Path(plan).is_file():
            fail(f"{plan}: plan: no such file")
        planner_id = "fixed-plan-v1"
        planner_config["plan"] = str(plan)
    if horizon is not None:
        planner_config["horizon"] = horizon
    from planner.registry import load_class

    load_class(planner_id)  # unknown ids fail here with a clear line
    cfg = TwinConfig(
        planner=planner_id, predictor=predictor or sc.run.predictor,
        seed=sc.run.seed if seed is None else seed, planner_config=planner_config,
        macro_step=sc.run.macro_step, mode=mode, logging=logging, rerun=rerun, max_sim_time=max_sim_time,
        bus=bus, bus_channel=channel or ("239.74.163.2" if bus == "udp_multicast" else
                                         "can0" if bus == "socketcan" else "hrc-twin-screwdriver"),
        external_emulator=external_emulator,
    )
    return sc, cfg


def wait_for_emulator(bus: str, channel: str, timeout_s: float) -> float:
    """Block until the external screwdriver emulator's heartbeat (SD_Heartbeat, every 100 ms) or a status frame
    is on the bus; return the seconds waited. A container started beside the emulator's is up before the
    emulator listens, so ``--external-emulator`` waits here instead of the first command going unanswered.

    Raises:
        TimeoutError: nothing from the emulator within ``timeout_s``.
    """
    import time

    from drivers.screwdriver.bus import open_bus
    from drivers.screwdriver.codec import HEARTBEAT_ID, STATUS_ID

    t0 = time.monotonic()
    listener = open_bus(bus, channel)
    try:
        while (left := timeout_s - (time.monotonic() - t0)) > 0:
            msg = listener.recv(min(left, 0.5))
            if msg is not None and msg.arbitration_id in (HEARTBEAT_ID, STATUS_ID):
                return time.monotonic() - t0
    finally:
        listener.shutdown()
    raise TimeoutError(f"no screwdriver heartbeat on {bus}:{channel} within {timeout_s:g} s")


def run_twin(scenario: str, *, out=None, quiet=False, emulator_timeout: float = 30.0, **kw) -> dict[str, Any]:
    from twin.cli import fail
    from twin.human_fmu import HumanFMUError
    from twin.orchestrator import Twin, TwinError

    console = Console(stderr=True)
    sc, cfg = resolve_config(scenario, **kw)
    if cfg.external_emulator:
        from drivers.screwdriver.bus import BusConfigError

        try:
            wait_for_emulator(cfg.bus, cfg.bus_channel, emulator_timeout)
        except (TimeoutError, BusConfigError) as exc:
            fail(f"--external-emulator: {exc}")
    run_id = f"{sc.name}-{cfg.planner}-s{cfg.seed}"
    out_dir = Path(out) if out else REPO_LOGS / run_id
    from planner.plan_file import PlanError

    try:
        twin = Twin(sc, cfg, out_dir=out_dir, run_id=run_id)
    except TwinError as exc:
        fail(f"{sc.path}: {exc}")
    except (PlanError, HumanFMUError) as exc:
        fail(str(exc))
    if quiet:
        summary = twin.run()
    else:
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[status]}"),
                      TimeElapsedColumn(), console=console, transient=False) as bar:
            job = bar.add_task(f"{sc.name} / {cfg.planner}", total=100.0, status="")

            def progress(t: float, estimate: float) -> None:
                bar.update(job, completed=min(99.0, 100.0 * t / estimate), status=f"sim {t:6.1f} s")

            summary = twin.run(progress)
            bar.update(job, completed=100.0, status=f"sim {summary['sim_time_s']:.1f} s")
    print_summary(summary, out_dir)
    if summary["interrupted"]:
        import typer

        raise typer.Exit(130)  # the logs are closed and readable; the shell still learns it was cut short
    return summary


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
