"""Run a sweep: expand the grid, skip finished episodes, run the rest on a backend, write the table and plots."""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.core.runfolder import sigterm_as_interrupt
from twin.experiment import backends, results
from twin.experiment.episode import is_finished
from twin.experiment.sweep import Episode, Sweep, load_sweep


@dataclass
class SweepReport:
    """What one invocation did, and where the results are."""

    sweep: Sweep
    folder: Path
    episodes: list[Episode]
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0
    files: dict[str, Path] = field(default_factory=dict)
    table: Any = None  # pandas.DataFrame

    @property
    def episodes_per_min(self) -> float:
        return 60.0 * len(self.ran) / self.wall_s if self.wall_s > 0 else 0.0


def run_sweep(sweep: Sweep | str | Path, *, logs: str | Path = "logs", backend: str = "local",
              workers: int | None = None, address: str | None = None, progress: bool = True,
              plots: bool = True) -> SweepReport:
    """Run every unfinished episode of ``sweep`` and (re)build the results table and plots.

    Args:
        sweep: A ``Sweep`` or the path of a sweep file.
        logs: Root folder; the sweep writes ``<logs>/<name>/``.
        backend: ``local`` (process pool) or ``ray``.
        workers: Local pool size / CPUs of a local Ray instance (default: one per core).
        address: Ray cluster to join (``HOST:PORT`` or ``auto``); ``None`` starts a local one.
        progress: Show a progress bar with ETA on stderr.
        plots: Write the per-planner KPI plots.

    Raises:
        BackendError: the backend cannot be used (e.g. ray is not installed).
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if backend not in ("local", "ray"):
        raise backends.BackendError(f"--backend: expected local or ray, got {backend!r}")
    if backend == "ray":
        backends.import_ray()  # fail before any work when it is missing
    folder = sweep.folder(Path(logs))
    folder.mkdir(parents=True, exist_ok=True)
    record = folder / "sweep.toml"  # what produced this folder, beside its results
    if sweep.path.is_file() and sweep.path.resolve() != record.resolve():
        shutil.copyfile(sweep.path, record)
    episodes = sweep.episodes(Path(logs))
    report = SweepReport(sweep=sweep, folder=folder, episodes=episodes)
    todo = []
    for ep in episodes:
        if is_finished(ep):
            report.skipped.append(ep.id)
        else:
            todo.append(ep)
    specs = [ep.to_dict() for ep in todo]
    n_workers = workers or backends.default_workers()
    t0 = time.perf_counter()
    if specs:
        stream = backends.run_local(specs, n_workers) if backend == "local" else \
            backends.run_ray(specs, workers, address)
        with sigterm_as_interrupt():
            _consume(stream, report, len(episodes), progress, f"{sweep.name} ({backend}, {sweep.engine})")
    report.wall_s = time.perf_counter() - t0
    df = results.table(sweep, episodes)
    report.table = df
    report.files.update(results.write_table(df, folder))
    if plots:
        expected = results.plot_paths(sweep, folder)
        if report.ran or report.errors or not all(p.is_file() for p in expected):
            expected = results.plot_planners(df, sweep, folder)
        # else: nothing changed since the plots were drawn; a resumed, finished sweep returns at once.
        for p in expected:
            report.files[p.stem + ".png"] = p
    return report


def _consume(stream, report: SweepReport, total: int, progress: bool, label: str) -> None:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    def record(res: dict[str, Any]) -> None:
        if res["status"] == "done":
            report.ran.append(res["id"])
        else:
            report.errors[res["id"]] = str(res.get("error"))

    if not progress:
        for res in stream:
            record(res)
        return
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("elapsed"),
               TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), TextColumn("{task.fields[last]}"))
    with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
        job = bar.add_task(label, total=total, completed=len(report.skipped), last="")
        for res in stream:
            record(res)
            bar.update(job, advance=1, last=f"{res['status']}: {res['id'][:40]}")
