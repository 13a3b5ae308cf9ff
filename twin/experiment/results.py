"""The sweep's results table (CSV and Parquet) and its KPI plots (PNG), built from the bundles on disk.

The table has one row per episode in grid order. Its columns split in two:
the grid point and the KPIs, which depend only on the sweep file and its
seeds (``deterministic_columns``), and the wall-clock figures
(``WALL_CLOCK_COLUMNS``), which differ from run to run and from machine to
machine and so are left out whenever two tables are compared.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from twin.experiment.episode import read_summary
from twin.experiment.sweep import GRID_KEYS, Episode, Sweep

WALL_CLOCK_COLUMNS = ("wall_s", "rtf", "planner_latency_ms")
KPI_COLUMNS = ("makespan_s", "safety_index", "tasks_done", "tasks_failed", "min_separation_m", "protective_stops",
               "time_in_stop_s", "violations", "unsafe_assignments", "idle_human_s", "idle_robot_s",
               "hand_path_length_m", "prediction_error_m", "can_frames", "sim_time_s")
# (column, axis label) of the per-planner plots.
PLOTTED = (("makespan_s", "makespan T [s]"), ("safety_index", "safety index S (001 Eq. 12)"),
           ("min_separation_m", "min separation [m]"), ("time_in_stop_s", "time in protective stop [s]"),
           ("idle_human_s", "idle human [s]"), ("idle_robot_s", "idle robot [s]"))


def row_of(ep: Episode, axes: Sequence[str]) -> dict[str, Any]:
    from twin.review.compare import flatten  # the one place that turns a summary into comparable numbers

    s = read_summary(ep.out_dir) or {}
    row: dict[str, Any] = {"episode": ep.id, "engine": ep.engine, "scenario": ep.scenario, "planner": ep.planner,
                           "seed": ep.seed}
    for k in axes:
        row[k] = ep.params.get(k)
    row.update({"finished": bool(s.get("finished")), "end_reason": s.get("end_reason")})
    row.update(flatten(s))
    row.update({"can_frames": s.get("can_frames"), "sim_time_s": s.get("sim_time_s"), "wall_s": s.get("wall_s")})
    return row


def table(sweep: Sweep, episodes: Sequence[Episode]):
    """The results as a ``pandas.DataFrame``, one row per episode in grid order."""
    import pandas as pd

    axes = [k for k in GRID_KEYS if k in sweep.grid]
    df = pd.DataFrame([row_of(ep, axes) for ep in episodes])
    for col in KPI_COLUMNS + WALL_CLOCK_COLUMNS:
        df[col] = pd.to_numeric(df[col], errors="coerce").astype("float64")
    return df


def deterministic_columns(df) -> list[str]:
    return [c for c in df.columns if c not in WALL_CLOCK_COLUMNS]


def write_table(df, folder: Path) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    csv = folder / "results.csv"
    parquet = folder / "results.parquet"
    df.to_csv(csv, index=False)
    df.to_parquet(parquet, index=False)
    # How each planner's episodes ended (finished, deadlock, blocked, max_sim_time...), counted.
    reasons = folder / "end_reasons.csv"
    counts = df.assign(end_reason=df["end_reason"].fillna("none").astype(str).str.split(" ").str[0])
    counts.groupby(["planner", "end_reason"]).size().rename("episodes").reset_index().to_csv(reasons, index=False)
    return {"csv": csv, "parquet": parquet, "end_reasons": reasons}


def _condition(row, axes: Sequence[str]) -> str:
    extra = ", ".join(f"{k}={row[k]}" for k in axes)
    return f"{row['scenario']}" + (f"\n{extra}" if extra else "")


def plot_paths(sweep: Sweep, folder: Path) -> list[Path]:
    """The PNGs ``plot_planners`` writes, in its order."""
    return [folder / "plots" / f"{p}.png" for p in sweep.planners] + [folder / "plots" / "kpis.png"]


def plot_planners(df, sweep: Sweep, folder: Path) -> list[Path]:
    """One PNG per planner: each KPI per condition (scenario x grid point), mean over seeds and every seed.

    Plus ``kpis.png``: the planners side by side, per scenario, so the
    comparison a sweep is usually run for is one picture.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes_keys = [k for k in GRID_KEYS if k in sweep.grid]
    out_dir = folder / "plots"
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    done = df[df["finished"]]
    conditions = list(dict.fromkeys(_condition(r, axes_keys) for _, r in df.iterrows()))
    for planner in sweep.planners:
        sub = done[done["planner"] == planner]
        # Only the KPIs this engine measures (the evaluator has no protective stops, idle times...).
        kpis = [(c, lab) for c, lab in PLOTTED if done[c].notna().any()] or list(PLOTTED[:3])
        rows = math.ceil(len(kpis) / 3)
        fig, axs = plt.subplots(rows, 3, figsize=(13, 3.9 * rows), constrained_layout=True, squeeze=False)
        for ax in axs.flat[len(kpis):]:
            ax.set_visible(False)
        for ax, (col, label) in zip(axs.flat, kpis, strict=False):
            for i, cond in enumerate(conditions):
                vals = [v for (_, r), v in zip(sub.iterrows(), sub[col], strict=True)
                        if _condition(r, axes_keys) == cond and isinstance(v, float) and math.isfinite(v)]
                if not vals:
                    continue
                ax.bar(i, sum(vals) / len(vals), color="#4c72b0", alpha=0.6, width=0.6)
                ax.scatter([i] * len(vals), vals, color="#222222", s=12, zorder=3)
            ax.set_xticks(range(len(conditions)), conditions, fontsize=7, rotation=30, ha="right")
            ax.set_xlim(-0.5 - 0.5 / len(conditions) ** 0.5, len(conditions) - 0.5 + 0.5 / len(conditions) ** 0.5)
            ax.set_title(label, fontsize=9)
            ax.grid(axis="y", alpha=0.3)
        n = len(sub)
        fig.suptitle(f"sweep {sweep.name}: {planner} ({sweep.engine}, {n} finished episodes; bar = mean over "
                     f"seeds {list(sweep.seeds)}, dots = single seeds)", fontsize=10)
        path = out_dir / f"{planner}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    written.append(_plot_overview(done, sweep, out_dir, plt))
    return written


def _plot_overview(done, sweep: Sweep, out_dir: Path, plt) -> Path:
    scenarios = [n for n, _ in sweep.scenarios]
    planners = list(sweep.planners)
    width = 0.8 / max(1, len(planners))
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.5), constrained_layout=True)
    for ax, (col, label) in zip(axs, PLOTTED[:3], strict=True):
        for j, planner in enumerate(planners):
            means = []
            for sc in scenarios:
                vals = done[(done["planner"] == planner) & (done["scenario"] == sc)][col].dropna()
                means.append(float(vals.mean()) if len(vals) else float("nan"))
            xs = [i + (j - (len(planners) - 1) / 2) * width for i in range(len(scenarios))]
            ax.bar(xs, means, width=width * 0.95, label=planner)
        ax.set_xticks(range(len(scenarios)), scenarios, fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axs[0].legend(fontsize=7)
    fig.suptitle(f"sweep {sweep.name}: planners per scenario (mean over seeds and grid points)", fontsize=10)
    path = out_dir / "kpis.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
