"""Side-by-side KPIs of several runs (``twin compare``): terminal table, CSV, HTML and bar plots.

A run with a readable ``run.mcap`` is measured from its MCAP (the same
numbers ``twin review`` shows); a run folder with only ``summary.json`` (a
sweep episode written with ``--no-log``) is measured from its summary. The
``source`` column says which. Reviewer notes and the latest verdict of each
run come from its ``review/notes.jsonl``.
"""

from __future__ import annotations

import csv
import html
import json
import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.review import notes as notes_mod
from twin.review import plots
from twin.review.kpis import recompute
from twin.review.log import RUN_FILE, ReviewError, read_run

SUMMARY_FILE = "summary.json"

# (column, header, digits) in table order; numbers are None where a run lacks them.
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("makespan_s", "makespan [s]", 2),
    ("safety_index", "safety index S", 4),
    ("tasks_done", "done", 0),
    ("tasks_failed", "failed", 0),
    ("min_separation_m", "min sep [m]", 3),
    ("protective_stops", "stops", 0),
    ("time_in_stop_s", "in stop [s]", 2),
    ("violations", "violations", 0),
    ("unsafe_assignments", "unsafe", 0),
    ("idle_human_s", "idle H [s]", 1),
    ("idle_robot_s", "idle R [s]", 1),
    ("hand_path_length_m", "hand path [m]", 3),
    ("prediction_error_m", "pred. err [m]", 3),
    ("planner_latency_ms", "latency [ms]", 2),
    ("rtf", "RTF", 1),
)
PLOTTED = ("makespan_s", "safety_index", "min_separation_m", "time_in_stop_s", "idle_human_s", "idle_robot_s")


@dataclass
class RunRow:
    """One run, flattened for the table."""

    label: str
    path: Path
    source: str
    scenario: str
    planner: str
    predictor: str
    seed: Any
    finished: bool | None
    values: dict[str, float | None]
    verdict: str | None
    notes: list[dict[str, Any]]


def _mean(xs: Sequence[float | None]) -> float | None:
    ys = [float(x) for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return statistics.fmean(ys) if ys else None


def flatten(s: dict[str, Any]) -> dict[str, float | None]:
    """The comparable numbers of a summary-shaped dict (lists become counts or means)."""
    idle = s.get("idle_time_s") or {}
    errs = [e.get("error_m") for e in s.get("prediction_error_m") or []]
    out = {
        "makespan_s": s.get("makespan_s"),
        "safety_index": s.get("safety_index"),
        "tasks_done": s.get("tasks_done"),
        "tasks_failed": s.get("tasks_failed"),
        "min_separation_m": s.get("min_separation_m"),
        "protective_stops": s.get("protective_stops"),
        "time_in_stop_s": s.get("time_in_stop_s"),
        "violations": len(s["violations"]) if isinstance(s.get("violations"), list) else s.get("violations"),
        "unsafe_assignments": s.get("unsafe_assignments"),
        "idle_human_s": idle.get("human"),
        "idle_robot_s": idle.get("robot"),
        "hand_path_length_m": s.get("hand_path_length_m"),
        "prediction_error_m": _mean(errs),
        "planner_latency_ms": _mean(s.get("planner_latency_ms") or []),
        "rtf": s.get("rtf"),
    }
    sup = s.get("supervisor")
    if isinstance(sup, dict):  # a supervised run (twin.live): interventions compare like the other KPIs
        out["supervisor_interventions"] = sup.get("interventions")
        out["supervisor_refused"] = sup.get("refused")
    return {k: (None if v is None else float(v)) for k, v in out.items()}


def find_runs(paths: Sequence[Path]) -> list[Path]:
    """Run folders among ``paths``: each path is a run folder, a ``run.mcap``, or a sweep folder of runs."""
    runs: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_file():
            if p.name not in (RUN_FILE, SUMMARY_FILE):
                raise ReviewError(f"{p}: expected a run folder, its {RUN_FILE}, or a sweep folder")
            runs.append(p.parent)
        elif p.is_dir():
            if (p / RUN_FILE).is_file() or (p / SUMMARY_FILE).is_file():
                runs.append(p)
                continue
            found = sorted({q.parent for pat in (f"*/{RUN_FILE}", f"*/{SUMMARY_FILE}", f"*/*/{RUN_FILE}",
                                                 f"*/*/{SUMMARY_FILE}") for q in p.glob(pat)})
            if not found:
                raise ReviewError(f"{p}: no run folders here (no {RUN_FILE} or {SUMMARY_FILE} in it or its subfolders)")
            runs += found
        else:
            raise ReviewError(f"{p}: no such file or folder")
    seen: set[Path] = set()
    unique = []
    for r in runs:
        key = r.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(r)
    return unique


def load_row(run: Path, label: str) -> RunRow:
    """Measure one run: from its MCAP when there is one, else from ``summary.json``."""
    mcap = run / RUN_FILE
    if mcap.is_file():
        s = recompute(read_run(mcap, with_geometry=False)).values
        source = RUN_FILE
    else:
        path = run / SUMMARY_FILE
        try:
            s = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ReviewError(f"{path}: unreadable summary ({type(exc).__name__}: {exc})") from None
        if not isinstance(s, dict) or "makespan_s" not in s:
            raise ReviewError(f"{path}: makespan_s: missing (not a twin summary)")
        source = SUMMARY_FILE
    notes = notes_mod.read_notes(run)
    return RunRow(label=label, path=run, source=source, scenario=str(s.get("scenario")),
                  planner=str(s.get("planner")), predictor=str(s.get("predictor")), seed=s.get("seed"),
                  finished=s.get("finished"), values=flatten(s), verdict=notes_mod.verdict(notes), notes=notes)


def labels_for(runs: Sequence[Path]) -> list[str]:
    """Shortest distinct labels: the fewest trailing path parts that tell the runs apart."""
    parts = [r.resolve().parts for r in runs]
    longest = max((len(p) for p in parts), default=1)
    for k in range(1, longest + 1):
        labels = ["/".join(p[-k:]) for p in parts]
        if len(set(labels)) == len(labels):
            return labels
    return [str(r) for r in runs]


def group_means(rows: Sequence[RunRow]) -> list[dict[str, Any]]:
    """Mean of every column per (scenario, planner, predictor), for seeds side by side."""
    groups: dict[tuple[str, str, str], list[RunRow]] = {}
    for r in rows:
        groups.setdefault((r.scenario, r.planner, r.predictor), []).append(r)
    out = []
    for (sc, pl, pr), rs in groups.items():
        out.append({"scenario": sc, "planner": pl, "predictor": pr, "runs": len(rs),
                    **{c: _mean([r.values[c] for r in rs]) for c, _, _ in COLUMNS}})
    return out


def _fmt(x: float | None, digits: int) -> str:
    if x is None:
        return "-"
    return f"{x:.0f}" if digits == 0 else f"{x:.{digits}f}"


def write_csv(rows: Sequence[RunRow], path: Path) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "scenario", "planner", "predictor", "seed", "finished", *(c for c, _, _ in COLUMNS),
                    "verdict", "notes", "source"])
        for r in rows:
            w.writerow([r.label, r.scenario, r.planner, r.predictor, r.seed, r.finished,
                        *("" if r.values[c] is None else repr(r.values[c]) for c, _, _ in COLUMNS),
                        r.verdict or "", len(r.notes), r.source])
    return path


def write_html(rows: Sequence[RunRow], groups: list[dict[str, Any]], png: Path, path: Path) -> Path:
    import base64

    e = html.escape
    head = "".join(f"<th>{e(h)}</th>" for h in ("run", "scenario", "planner", "predictor", "seed", "finished",
                                                 *(h for _, h, _ in COLUMNS), "verdict", "notes", "source"))
    body = []
    for r in rows:
        cells = [e(r.label), e(r.scenario), e(r.planner), e(r.predictor), e(str(r.seed)), e(str(r.finished))]
        cells += [f'<span data-key="{c}" data-value="{e(json.dumps(r.values[c]))}">{_fmt(r.values[c], d)}</span>'
                  for c, _, d in COLUMNS]
        notes = "<br>".join(e(f"{n.get('at', '')} {n.get('by', '')}: {n.get('note', '')}") for n in r.notes)
        cells += [e(r.verdict or "-"), notes or "-", e(r.source)]
        body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    ghead = "".join(f"<th>{e(h)}</th>" for h in ("scenario", "planner", "predictor", "runs",
                                                  *(h for _, h, _ in COLUMNS)))
    gbody = ["<tr>" + "".join(f"<td>{c}</td>" for c in (e(g["scenario"]), e(g["planner"]), e(g["predictor"]),
                                                       str(g["runs"]), *(_fmt(g[c], d) for c, _, d in COLUMNS)))
             + "</tr>" for g in groups]
    img = "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode()
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>hrc-twin compare</title>
<style>
body {{ font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; color: #222; margin: 18px 28px;
       font-size: 13px; }}
h1 {{ font-size: 20px; }} h2 {{ font-size: 16px; margin-top: 26px; border-bottom: 1px solid #ccc; }}
table {{ border-collapse: collapse; }} th, td {{ border: 1px solid #d5d5d5; padding: 3px 7px; text-align: left; }}
th {{ background: #f2f2f2; }} img {{ max-width: 100%; border: 1px solid #e2e2e2; }}
</style></head><body>
<h1>Compare: {len(rows)} runs</h1>
<h2>Runs</h2><table id="runs"><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>
<h2>Means per scenario, planner and predictor</h2>
<table id="groups"><thead><tr>{ghead}</tr></thead><tbody>{''.join(gbody)}</tbody></table>
<h2>KPIs</h2><img src="{img}" alt="KPI bar plots">
</body></html>
"""
    path.write_text(page, encoding="utf-8")
    return path


def compare(runs: Sequence[Path], out_dir: Path, progress=None) -> tuple[list[RunRow], dict[str, Path]]:
    """Load the run folders ``runs`` (see :func:`find_runs`) and write ``compare.csv``, ``.html`` and ``.png``.

    ``progress()`` is called once per run loaded.
    """
    labels = labels_for(runs)
    rows = []
    for run, label in zip(runs, labels, strict=True):
        rows.append(load_row(run, label))
        if progress is not None:
            progress()
    out_dir.mkdir(parents=True, exist_ok=True)
    groups = group_means(rows)
    png = plots.bars([r.label for r in rows], {c: [r.values[c] for r in rows] for c in PLOTTED},
                     out_dir / "compare.png")
    files = {"csv": write_csv(rows, out_dir / "compare.csv"), "png": png}
    files["html"] = write_html(rows, groups, png, out_dir / "compare.html")
    return rows, files
