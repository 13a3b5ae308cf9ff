"""What-if: replay a recorded run to a round, branch it with another decision, and compare the two ends.

``twin whatif RUN --at-round N | --at-time T [--assign TASK=WORKER ...] [--planner P] [-P k=v] --out DIR``

1. **Rebuild.** The run's MCAP carries everything that made it: the scenario (its TOML source, checked against
   the recorded SHA-256), the seed, the planner and the whole configuration. :func:`read_recording` rebuilds
   the scenario and the :class:`~twin.core.config.TwinConfig` from them.
2. **Replay.** The twin runs from the start, recording into memory (:class:`twin.core.recorder.memory.MemorySink`),
   and pauses before round N (``--at-time T``: before the first round at or after T). Up to there the replay
   must be the recording -- every decision and its time, every finished task with its worker, times and
   outcome; the first difference is refused in one line (a tampered log, another version of the twin).
3. **Fork.** A snapshot of the whole run (:mod:`twin.core.context`) at the pause. The baseline goes on as it was
   recorded; the branch is a fork of the snapshot that takes round N's decision from ``--assign`` (the named
   workers' assignments, the planner deciding for the others; each must pass the rule book's admission, else
   one line naming the rule) and/or decides with ``--planner`` from there on. The branch records to its own
   run folder, whose sinks first hear the recording up to the fork, so it opens in the viewers like any run.
4. **Report.** ``report.json`` (``fork``, ``baseline``, ``branch``: makespan, assignments, protective stops,
   min separation, violations), ``report.md`` and ``report.html`` with the two Gantt charts one above the
   other, the fork and the first divergence marked, and the KPI differences.

The same fork answers the live supervisor's ``/supervisor/whatif`` and the ``lookahead-v1`` planner
(:func:`twin.core.branch.branch_kpis`): each alternative for the pending decision rolled forward in a reused
branch twin, recording off.
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from planner.domain import Assignment
from twin.errors import UserError


class WhatIfError(UserError):
    """A what-if that cannot be asked (bad input, or a replay that differs from its recording); one line."""


# -- the recording ---------------------------------------------------------------------------------------

@dataclass
class Recording:
    path: Path
    scenario: Any  # twin.core.scenario.Scenario
    config: Any  # twin.core.config.TwinConfig
    run_id: str
    summary: dict[str, Any]  # the final /kpi record: the run's deterministic summary
    verified: bool  # the scenario's source matched its recorded hash


def read_recording(run: str | Path, workdir: Path) -> Recording:
    """The recorded run behind ``run`` (a run folder or its MCAP), rebuilt; its scenario source is written to
    ``workdir/scenario.toml`` so that the branch's own log names a real file with the same content hash."""
    from twin.core.components.safety import SSMConfig
    from twin.core.config import TwinConfig
    from twin.core.scenario import ScenarioError, from_dict, load
    from twin.review.log import read_run

    log = read_run(run, with_geometry=False)
    path = log.path
    meta = log.scenario_meta
    if log.final_kpi is None:
        raise WhatIfError(f"{path}: the run has no final KPI record (it did not end; was it killed?)")
    source = meta.get("source")
    recorded_hash = meta.get("sha256")
    workdir.mkdir(parents=True, exist_ok=True)
    verified = False
    try:
        if source is not None:
            if recorded_hash and hashlib.sha256(source.encode()).hexdigest() != recorded_hash:
                raise WhatIfError(f"{path}: metadata scenario.source: its SHA-256 is not the recorded "
                                  f"{recorded_hash[:12]}... (the log was changed)")
            if json.loads(meta.get("toml", "null")) not in (None, tomllib.loads(source)):
                raise WhatIfError(f"{path}: metadata scenario: source and toml disagree (the log was changed)")
            file = workdir / (Path(str(meta.get("file") or "scenario.toml")).name or "scenario.toml")
            file.write_text(source)
            scenario = load(file)
            verified = True
        else:  # a log from before the source was recorded: the resolved document, unverified
            scenario = from_dict(log.scenario_raw, label=f"{path}: scenario")
    except ScenarioError as exc:
        raise WhatIfError(f"{path}: the recorded scenario does not load: {exc}") from None
    known = {f.name for f in fields(TwinConfig)}
    cfg_fields = {k: v for k, v in log.config.items() if k in known}
    if isinstance(cfg_fields.get("ssm"), dict):
        cfg_fields["ssm"] = SSMConfig(**cfg_fields["ssm"])
    if isinstance(cfg_fields.get("sinks"), list):
        cfg_fields["sinks"] = tuple(cfg_fields["sinks"])
    try:
        config = TwinConfig(**cfg_fields)
    except TypeError as exc:
        raise WhatIfError(f"{path}: metadata config: {exc}") from None
    run_id = str(log.config.get("run_id") or path.parent.name)
    return Recording(path, scenario, config, run_id, log.final_kpi, verified)


def parse_assign(items: list[str]) -> list[Assignment]:
    out: list[Assignment] = []
    for item in items:
        task, sep, worker = item.partition("=")
        if not sep or not task.strip() or worker.strip() not in ("human", "robot"):
            raise WhatIfError(f"--assign {item!r}: expected TASK=human or TASK=robot")
        if any(a.task == task.strip() for a in out) or any(a.worker == worker.strip() for a in out):
            raise WhatIfError(f"--assign {item!r}: one assignment per task and per worker in a round")
        out.append(Assignment(task.strip(), worker.strip()))  # type: ignore[arg-type]
    return out


def replay_difference(twin, recorded: dict[str, Any]) -> str | None:
    """The first place where the replay so far differs from the recording: decisions (round, time, what)
    and finished tasks (task, worker, times, outcome)."""
    rounds = twin.metrics.rounds
    rec_rounds = recorded.get("rounds", [])
    for i, r in enumerate(rounds):
        if i >= len(rec_rounds):
            return f"round {r['round']}: the replay decides at {r['t_s']} s, the recording has no such round"
        want = rec_rounds[i]
        for key in ("round", "t_s", "decision"):
            if json.loads(json.dumps(r[key])) != want.get(key):
                return f"round {r['round']}: {key} is {r[key]!r} in the replay, {want.get(key)!r} in the recording"
    done = twin.metrics.assignments
    rec_done = recorded.get("assignments", [])
    for i, a in enumerate(done):
        if i >= len(rec_done):
            return f"task {a['task']}: ended at {a['end_s']} s in the replay, not in the recording"
        if a != rec_done[i]:
            return f"task {a['task']}: {a} in the replay, {rec_done[i]} in the recording"
    return None


# -- KPIs of a branch --------------------------------------------------------------------------------------

def kpis(summary: dict[str, Any]) -> dict[str, Any]:
    return {
        "makespan_s": summary["makespan_s"],
        "finished": summary["finished"],
        "end_reason": summary["end_reason"],
        "tasks_done": summary["tasks_done"],
        "assignments": [{k: a.get(k) for k in ("task", "worker", "start_s", "end_s", "outcome")}
                        for a in summary["assignments"]],
        "protective_stops": summary["protective_stops"],
        "time_in_stop_s": summary["time_in_stop_s"],
        "min_separation_m": summary["min_separation_m"],
        "min_separation_pair": summary.get("min_separation_pair"),
        "violations": summary["violations"],
        "violation_counts": summary.get("violation_counts", {}),
        "rounds": [{"round": r["round"], "t_s": r["t_s"], "decision": r["decision"]} for r in summary["rounds"]],
    }


def divergence(base: dict[str, Any], branch: dict[str, Any]) -> dict[str, Any] | None:
    """Where the branch first starts something else than the baseline (in start order)."""
    a = sorted(base["assignments"], key=lambda x: (x["start_s"], x["worker"]))
    b = sorted(branch["assignments"], key=lambda x: (x["start_s"], x["worker"]))
    for x, y in zip(a, b, strict=False):
        if (x["task"], x["worker"], x["start_s"]) != (y["task"], y["worker"], y["start_s"]):
            t = min(x["start_s"], y["start_s"])
            return {"t_s": t, "baseline": f"{x['task']}->{x['worker']} at {x['start_s']:g} s",
                    "branch": f"{y['task']}->{y['worker']} at {y['start_s']:g} s"}
    if len(a) != len(b):
        longer, name = (a, "baseline") if len(a) > len(b) else (b, "branch")
        x = longer[min(len(a), len(b))]
        return {"t_s": x["start_s"], name: f"{x['task']}->{x['worker']} at {x['start_s']:g} s"}
    return None


DIFF_KEYS = ("makespan_s", "protective_stops", "time_in_stop_s", "min_separation_m", "tasks_done")


def differences(base: dict[str, Any], branch: dict[str, Any]) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for k in DIFF_KEYS:
        x, y = base.get(k), branch.get(k)
        out[k] = None if x is None or y is None else (y - x if isinstance(x, int) and isinstance(y, int)
                                                      else round(float(y) - float(x), 6))
    out["violations"] = len(branch["violations"]) - len(base["violations"])
    return out


# -- the command -------------------------------------------------------------------------------------------

@dataclass
class Request:
    """A checked what-if: the recording rebuilt and the change that the branch makes."""

    recording: Recording
    out: Path
    at_round: int | None
    at_time: float | None
    forced: list[Assignment]
    planner: str | None
    params: dict[str, Any]
    rerun: bool


def prepare(run: str | Path, out: Path, *, at_round: int | None = None, at_time: float | None = None,
            assign: list[str] | tuple[str, ...] = (), planner: str | None = None,
            params: dict[str, Any] | None = None, rerun: bool = True) -> Request:
    """Check a what-if's input and rebuild its recording (WhatIfError, one line, for anything wrong)."""
    if (at_round is None) == (at_time is None):
        raise WhatIfError("give one of --at-round N and --at-time T")
    if at_round is not None and at_round < 1:
        raise WhatIfError(f"--at-round: expected a round >= 1, got {at_round}")
    if at_time is not None and not (math.isfinite(at_time) and at_time >= 0):
        raise WhatIfError(f"--at-time: expected seconds >= 0, got {at_time}")
    forced = parse_assign(list(assign))
    if params and planner is None:
        raise WhatIfError("-P: the branch's planner options need --planner")
    out = Path(out)
    rec = read_recording(run, out)
    rounds = rec.summary.get("rounds", [])
    if at_round is not None and at_round > len(rounds):
        raise WhatIfError(f"--at-round {at_round}: the run has {len(rounds)} rounds")
    for a in forced:
        if a.task not in rec.scenario.product.ids:
            raise WhatIfError(f"--assign {a.task}={a.worker}: no task {a.task!r} in {rec.scenario.name}")
    if planner is not None:
        from planner.registry import PlannerError, load_class

        try:
            load_class(planner)
        except PlannerError as exc:
            raise WhatIfError(f"--planner: {exc}") from None
    return Request(rec, out, at_round, at_time, forced, planner, dict(params or {}), rerun)


def whatif(run: str | Path, out: Path, *, progress=None, **options: Any) -> dict[str, Any]:
    """:func:`prepare`, then :func:`execute`."""
    return execute(prepare(run, out, **options), progress)


def execute(req: Request, progress=None) -> dict[str, Any]:
    """Replay the recording to the fork point, branch it, run both to the end and write the report.

    Returns the report (``report.json``'s content). Raises WhatIfError (one line) for a replay that differs
    from its recording before the fork, or a forced assignment the rule book refuses there."""
    from twin.core.orchestrator import Twin
    from twin.core.recorder.memory import MemorySink

    rec, at_round, at_time, forced = req.recording, req.at_round, req.at_time, req.forced
    scenario, cfg, recorded = rec.scenario, rec.config, rec.summary
    memory = MemorySink()
    base = Twin(scenario, replace(cfg, logging=False), None, run_id=rec.run_id, sinks=[memory])
    if at_round is not None:
        base.pause_at_round = at_round
    else:
        base.pause_at_step = int(math.ceil(at_time / cfg.macro_step - 1e-9))
    fork: dict[str, Any] = {}

    def on_pause(tw) -> None:
        if "snapshot" in fork:
            return
        if at_time is not None and "at_step" not in fork:
            fork["at_step"] = tw.n  # the time reached: fork before the next round
            tw.pause_at_round = tw.state.round + 1
            return
        diff = replay_difference(tw, recorded)
        if diff is not None:
            raise WhatIfError(f"{rec.path}: the replay differs from the recording before the fork: {diff}")
        fork["round"] = tw.state.round + 1
        fork["t_s"] = round(tw.n * tw.h, 6)
        fork["snapshot"] = tw.snapshot()
        fork["prefix"] = memory.mark()
        _check_assign(tw, forced)

    base.keep_open = True  # the branch reuses it, restored to the fork (reset by restore)
    try:
        return _branch(req, base, memory, fork, progress, on_pause)
    finally:
        base.close()


def _branch(req: Request, base, memory, fork: dict[str, Any], progress, on_pause) -> dict[str, Any]:
    from twin.core.master import Forced
    from twin.core.recorder.memory import MemorySink

    rec, out, at_round, at_time = req.recording, req.out, req.at_round, req.at_time
    forced, planner, params, rerun = req.forced, req.planner, req.params, req.rerun
    scenario, cfg, recorded = rec.scenario, rec.config, rec.summary
    base_summary = base.run(progress=progress, on_pause=on_pause)
    if base_summary["interrupted"]:
        raise KeyboardInterrupt
    if "snapshot" not in fork:
        raise WhatIfError(f"{rec.path}: the run ended before the fork point (no round "
                          f"{'at or after ' + format(at_time, 'g') + ' s' if at_time is not None else at_round})")
    base_k = kpis(base_summary)
    base_diff = replay_difference(base, recorded)
    branch_dir = out / "branch"
    branch_memory = MemorySink()
    branch = base.rearm(fork["snapshot"], out_dir=branch_dir, sinks=[branch_memory], prefix=fork["prefix"],
                        run_id=rec.run_id if not (forced or planner) else f"{rec.run_id}-whatif", logging=True,
                        rerun=rerun and cfg.rerun)
    if planner is not None:
        branch.use_planner(planner, params or {})
    if forced:
        branch.forced[fork["round"]] = Forced(tuple(forced), merge=True)
    branch_summary = branch.run(progress=progress)
    if branch_summary["interrupted"]:
        raise KeyboardInterrupt  # the branch's run folder is closed and readable
    branch_k = kpis(branch_summary)
    report = {
        "run": str(rec.path),
        "scenario": scenario.name,
        "scenario_verified": rec.verified,
        "seed": cfg.seed,
        "planner": cfg.planner,
        "fork": {"round": fork["round"], "t_s": fork["t_s"]},
        "change": {"assign": [f"{a.task}={a.worker}" for a in forced], "planner": planner, "params": params or {}},
        "replay": "identical to the recording up to the fork",
        "baseline_reproduces_recording": base_diff is None,
        **({"baseline_difference": base_diff} if base_diff else {}),
        "baseline": base_k,
        "branch": branch_k,
        "divergence": divergence(base_k, branch_k),
        "differences": differences(base_k, branch_k),
        "branch_run": str(branch_dir),
    }
    write_report(report, out, _stops(memory), _stops(branch_memory))
    return report


def _check_assign(tw, forced: list[Assignment]) -> None:
    """Each forced assignment must pass the rule book's admission at the fork (planner.rules.admission)."""
    from planner import rules

    if not forced:
        return
    state = tw.cell_state(tw.n * tw.h)
    taken: list[Assignment] = []
    for a in forced:
        v = rules.admission(tw.product, state, a.worker, a.task, taken=taken, blocked=state.blocked)
        if v is not None:
            raise WhatIfError(f"--assign {a.task}={a.worker}: refused at round {tw.state.round + 1} "
                              f"(t = {tw.n * tw.h:g} s) by the rule book: {v.kind.value}: {v.detail}")
        taken.append(a)


def _stops(memory) -> list[tuple[float, float]]:
    """The protective stops a run's memory sink heard, a stop still on at the end closed there."""
    from twin.review.kpis import stop_intervals_of

    events = memory.events()
    end = events[-1][0] if events else 0.0
    stops = [{"t_s": t, "active": r.active} for t, r in events if getattr(r, "kind", "") == "protective_stop"]
    return [(a, end if b is None else b) for a, b in stop_intervals_of(stops)]


# -- the report --------------------------------------------------------------------------------------------

def gantt_pair(report: dict[str, Any], base_stops, branch_stops, path: Path) -> Path:
    from twin.review import plots

    base, branch = report["baseline"], report["branch"]
    end = max(base["makespan_s"], branch["makespan_s"], 1e-3)
    fig, axes = plots.plt.subplots(2, 1, figsize=(11, 6.4), sharex=True)
    marks = [(report["fork"]["t_s"], f"fork (round {report['fork']['round']})", "#333333")]
    if report["divergence"] is not None:
        marks.append((report["divergence"]["t_s"], "first divergence", "#d62728"))
    for ax, k, stops, name in ((axes[0], base, base_stops, "baseline (as recorded)"),
                               (axes[1], branch, branch_stops, "branch: " + _change_text(report))):
        plots.draw_gantt(ax, k["assignments"], k["rounds"], stops, end, legend=ax is axes[1], marks=marks)
        n = k["protective_stops"]
        ax.set_title(f"{name}: makespan {k['makespan_s']:.1f} s, {n} protective stop{'' if n == 1 else 's'}",
                     fontsize=10)
    axes[0].set_xlabel("")
    fig.suptitle(f"what-if on {report['scenario']} (seed {report['seed']}, {report['planner']})", fontsize=11)
    return plots.save(fig, path)


def _change_text(report: dict[str, Any]) -> str:
    c = report["change"]
    parts = [*c["assign"]]
    if c["planner"]:
        parts.append(f"planner {c['planner']}" + "".join(f" {k}={v}" for k, v in c["params"].items()))
    return ", ".join(parts) or "no change"


def _rows(report: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    b, x, d = report["baseline"], report["branch"], report["differences"]

    def f(v, unit=""):
        return "-" if v is None else (f"{v:.3f}{unit}" if isinstance(v, float) else f"{v}{unit}")

    return [
        ("makespan", f(b["makespan_s"], " s"), f(x["makespan_s"], " s"), f(d["makespan_s"], " s")),
        ("tasks done", f(b["tasks_done"]), f(x["tasks_done"]), f(d["tasks_done"])),
        ("protective stops", f(b["protective_stops"]), f(x["protective_stops"]), f(d["protective_stops"])),
        ("time in stop", f(b["time_in_stop_s"], " s"), f(x["time_in_stop_s"], " s"), f(d["time_in_stop_s"], " s")),
        ("min separation", f(b["min_separation_m"], " m"), f(x["min_separation_m"], " m"),
         f(d["min_separation_m"], " m")),
        ("violations", f(len(b["violations"])), f(len(x["violations"])), f(d["violations"])),
        ("end", b["end_reason"], x["end_reason"], ""),
    ]


def write_report(report: dict[str, Any], out: Path, base_stops, branch_stops) -> None:
    out.mkdir(parents=True, exist_ok=True)
    gantt_pair(report, base_stops, branch_stops, out / "gantt.png")
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    dv = report["divergence"]
    div_text = ("the branch decides as the baseline throughout" if dv is None else
                f"first divergence at {dv['t_s']:g} s: baseline {dv.get('baseline', '-')}, "
                f"branch {dv.get('branch', '-')}")
    head = (f"What-if on `{report['run']}`: fork before round {report['fork']['round']} "
            f"(t = {report['fork']['t_s']:g} s), {_change_text(report)}.")
    md = [f"# What-if: {report['scenario']}", "", head, "", f"Replay: {report['replay']}. {div_text}.", "",
          "![baseline above, branch below](gantt.png)", "",
          "| KPI | baseline | branch | branch - baseline |", "| --- | ---: | ---: | ---: |"]
    md += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in _rows(report)]
    md += ["", f"The branch's run folder: `{report['branch_run']}` (`twin review`, `twin view`)."]
    if not report["baseline_reproduces_recording"]:
        md += ["", f"Note: after the fork the baseline differs from the recording: {report['baseline_difference']}."]
    (out / "report.md").write_text("\n".join(md) + "\n")
    rows = "".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td><td>{html.escape(c)}</td>"
                   f"<td>{html.escape(d)}</td></tr>" for a, b, c, d in _rows(report))
    (out / "report.html").write_text(
        "<!doctype html><html><head><meta charset='utf-8'><title>what-if</title>"
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:4px 10px;text-align:right}td:first-child{text-align:left}</style>"
        f"</head><body><h1>What-if: {html.escape(report['scenario'])}</h1><p>{html.escape(head)}</p>"
        f"<p>Replay: {html.escape(report['replay'])}. {html.escape(div_text)}.</p>"
        "<img src='gantt.png' alt='baseline above, branch below' style='width:100%'>"
        f"<table><tr><th>KPI</th><th>baseline</th><th>branch</th><th>branch - baseline</th></tr>{rows}</table>"
        f"<p>The branch's run folder: <code>{html.escape(report['branch_run'])}</code></p></body></html>\n")
