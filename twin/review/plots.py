"""Matplotlib (Agg) figures of a run, drawn from its log alone.

Each function takes the data it draws and a path, writes one PNG and returns
the path. Colours: human tasks orange, robot tasks blue, failures red,
protective stops grey bands -- the same everywhere in the report.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Patch  # noqa: E402

from twin.review.log import RunLog, SceneSample, TfSample  # noqa: E402

WORKER_COLOURS = {"human": "#e08a2c", "robot": "#3a6fb0"}
FAIL_COLOUR = "#c62828"
STOP_COLOUR = "#9e9e9e"
PAUSE_COLOUR = "#29b6f6"
# Supervisor interventions on the Gantt chart (twin.live): action -> (marker, colour); refused ones hollow.
SUPERVISOR_MARKS = {"veto": ("X", "#b71c1c"), "reassign": ("D", "#6a1b9a"), "hazard": ("^", "#000000"),
                    "param": ("*", "#ef6c00"), "timeout": ("s", "#795548")}
STATE_COLOURS = {"pending": "#333333", "active": "#1e64ff", "done": "#bdbdbd", "failed": FAIL_COLOUR}
DPI = 110


def save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def gantt(bars: Sequence[dict[str, Any]], rounds: Sequence[dict[str, Any]],
          stops: Sequence[tuple[float, float]], end_s: float, path: Path, title: str = "",
          interventions: Sequence[dict[str, Any]] = (), pauses: Sequence[tuple[float, float]] = (),
          breaches: Sequence[float] = ()) -> Path:
    """Human and robot tasks over simulated time (001 Fig. 15 style): the review's chart of a run and
    ``twin reproduce``'s of an evaluator result.

    Args:
        bars: ``{task, worker, start_s, end_s, outcome}`` (an attempt still running has ``outcome="running"``);
            with ``work_s`` the worker moves from ``start_s`` (hatched, white) and removes from ``work_s``.
        rounds: ``{round, t_s, replan}`` -- every planning round is a tick; a re-plan (the round right after a
            failure) a red dashed line. With none (an evaluator result) the legend leaves out what only a
            run's log has (running attempts, stops, rounds).
        stops: protective stops as ``(start_s, end_s)``.
        end_s: the end of the time axis.
        interventions: the supervisor's actions (``/supervisor``): vetoes, reassigns, hazard marks and
            parameter changes are marked at their time (refused ones hollow); approvals are not drawn.
        pauses: supervisor pauses as ``(start_s, end_s)``, shaded.
        breaches: times the separation was breached, red dotted lines.
    """
    fig, ax = plt.subplots(figsize=(11, 2.9))
    draw_gantt(ax, bars, rounds, stops, end_s, interventions=interventions, pauses=pauses, breaches=breaches)
    if title:
        ax.set_title(title, fontsize=10)
    return save(fig, path)


def draw_gantt(ax, bars: Sequence[dict[str, Any]], rounds: Sequence[dict[str, Any]],
               stops: Sequence[tuple[float, float]], end_s: float, *, interventions: Sequence[dict[str, Any]] = (),
               pauses: Sequence[tuple[float, float]] = (), breaches: Sequence[float] = (), legend: bool = True,
               marks: Sequence[tuple[float, str, str]] = ()) -> None:
    """:func:`gantt` into ``ax`` (one of several charts in a figure); ``marks`` are labelled vertical lines
    ``(t_s, label, colour)`` (a what-if's fork and first divergence)."""
    rows = {"robot": 0, "human": 1}
    for s0, s1 in stops:
        ax.axvspan(s0, s1, color=STOP_COLOUR, alpha=0.35, lw=0, zorder=0)
    for b in bars:
        y = rows[b["worker"]]
        failed = b["outcome"] not in ("done", "running")
        colour = FAIL_COLOUR if failed else WORKER_COLOURS[b["worker"]]
        start = b["start_s"]
        if b.get("work_s") is not None and b["work_s"] > start:
            ax.barh(y, b["work_s"] - start, left=start, height=0.6, color="white",
                    edgecolor=WORKER_COLOURS[b["worker"]], lw=0.6, hatch="//", zorder=2)
            start = b["work_s"]
        width = max(b["end_s"] - start, 1e-3)
        ax.barh(y, width, left=start, height=0.6, color=colour, edgecolor="black", lw=0.6,
                hatch="///" if failed else ("..." if b["outcome"] == "running" else None), zorder=2)
        box = {"facecolor": "white", "alpha": 0.85, "lw": 0, "pad": 1.0} if failed or b["outcome"] == "running" else None
        ax.text(start + width / 2, y, str(b["task"]), ha="center", va="center", fontsize=8,
                color="black" if box else "white", bbox=box, zorder=3)
    for t in breaches:
        ax.axvline(t, color=FAIL_COLOUR, ls=":", lw=1.4, zorder=1)
    for s0, s1 in pauses:
        ax.axvspan(s0, s1, color=PAUSE_COLOUR, alpha=0.25, lw=0, zorder=0)
    for iv in interventions:
        style = SUPERVISOR_MARKS.get(iv["action"])
        if style is None:
            continue
        marker, colour = style
        y = rows.get(iv.get("worker") or "", 1.55 if iv["action"] != "param" else -0.45)
        y = y + 0.38 if iv.get("worker") else y
        ax.plot([iv["t_s"]], [y], marker=marker, ms=8, ls="", zorder=4, markeredgecolor=colour,
                markerfacecolor=colour if iv["accepted"] else "none", markeredgewidth=1.5)
    for r in rounds:
        if r.get("replan"):
            ax.axvline(r["t_s"], color=FAIL_COLOUR, ls="--", lw=1.0, zorder=1)
        ax.plot([r["t_s"]], [1.55], marker="v", color="#555555", ms=4, zorder=3)
    ax.set_yticks([0, 1], ["robot", "human"])
    ax.set_ylim(-0.6, 1.75)
    ax.set_xlim(0, max(end_s, 1e-3) * 1.01)
    ax.set_xlabel("simulated time [s]")
    ax.grid(axis="x", alpha=0.3)
    handles = [Patch(color=WORKER_COLOURS["human"], label="human task"),
               Patch(color=WORKER_COLOURS["robot"], label="robot task"),
               Patch(facecolor=FAIL_COLOUR, hatch="///", edgecolor="black", label="failed attempt")]
    if any(b.get("work_s") is not None for b in bars):
        handles.append(Patch(facecolor="white", hatch="//", edgecolor="#555555", label="moving"))
    if rounds:
        handles += [Patch(facecolor="white", hatch="...", edgecolor="black", label="running at the end"),
                    Patch(color=STOP_COLOUR, alpha=0.35, label="protective stop"),
                    plt.Line2D([], [], color=FAIL_COLOUR, ls="--", label="re-plan"),
                    plt.Line2D([], [], color="#555555", marker="v", ls="", label="planning round")]
    if breaches:
        handles.append(plt.Line2D([], [], color=FAIL_COLOUR, ls=":", lw=1.4, label="separation breached"))
    if interventions or pauses:
        handles += [plt.Line2D([], [], marker=m, color=c, ls="", label=f"supervisor {a}")
                    for a, (m, c) in SUPERVISOR_MARKS.items() if any(i["action"] == a for i in interventions)]
        if pauses:
            handles.append(Patch(color=PAUSE_COLOUR, alpha=0.25, label="supervisor pause"))
    for t, label, colour in marks:
        ax.axvline(t, color=colour, ls="-.", lw=1.3, zorder=4)
        handles.append(plt.Line2D([], [], color=colour, ls="-.", lw=1.3, label=label))
    if legend:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.32), ncol=min(7, len(handles)),
                  fontsize=8, frameon=False)


def distances(log: RunLog, stops: Sequence[tuple[float, float]], path: Path) -> Path:
    """Separation vs the protective distance S_p, the stop distance and the human's safety range."""
    k = dict(log.kpi)
    t = k["t_s"]
    if len(t):
        # Samples are written while something changes and hold until the next one (the last, until the
        # run ended): drawn as steps, out to the end.
        fin = log.last("run_finished")
        end = float(fin["t_s"]) if fin is not None else float(t[-1])
        if end > float(t[-1]):
            k = {name: np.append(v, v[-1]) for name, v in k.items()}
            k["t_s"][-1] = end
            t = k["t_s"]
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(11, 4.6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    for s0, s1 in stops:
        for a in (ax, ax2):
            a.axvspan(s0, s1, color=STOP_COLOUR, alpha=0.35, lw=0)
    if len(t):
        held = {"drawstyle": "steps-post"}
        body = "hand_separation_m" in k
        ax.plot(t, k["separation_m"], color="black", lw=1.2,
                label="separation (whole body to whole robot)" if body else "separation (hand to tool)", **held)
        if body:
            ax.plot(t, k["hand_separation_m"], color="#7b7b7b", lw=0.9, ls="-.", label="hand to tool (hand only)",
                    **held)
        ax.plot(t, k["protective_distance_m"], color="#c62828", lw=1.0, label="protective distance $S_p$ (ISO/TS 15066)",
                **held)
        ax.plot(t, k["stop_distance_m"], color="#c62828", lw=0.8, ls=":", label="stop distance", **held)
        ax.plot(t, k["safety_range_m"], color=WORKER_COLOURS["human"], lw=1.0, ls="--",
                label="human safety range SR (001 Eq. 1)", **held)
        ax2.plot(t, k["speed_override"], color=WORKER_COLOURS["robot"], lw=1.0, **held)
        top = float(np.nanpercentile(k["separation_m"], 98)) if np.isfinite(k["separation_m"]).any() else 1.0
        ax.set_ylim(0, max(top * 1.1, float(np.nanmax(k["stop_distance_m"])) * 1.2, 0.1))
    ax.set_ylabel("distance [m]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    ax2.set_ylabel("speed\noverride")
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_xlabel("simulated time [s]")
    ax2.grid(alpha=0.3)
    return save(fig, path)


def separation_by_part(log: RunLog, stops: Sequence[tuple[float, float]], path: Path) -> Path:
    """The whole-body separation drawn in the colour of the body part that is closest at each sample, with the
    robot link of the closest pair as the marker (ISO/TS 15066 5.5.4 on the whole body)."""
    k = log.kpi
    t = k["t_s"]
    parts = k.get("closest_human_part", np.array([]))
    links = k.get("closest_robot_link", np.array([]))
    fig, ax = plt.subplots(figsize=(11, 3.6))
    for s0, s1 in stops:
        ax.axvspan(s0, s1, color=STOP_COLOUR, alpha=0.35, lw=0)
    names = [p for p in dict.fromkeys(parts.tolist()) if p]
    cmap = plt.get_cmap("tab10")
    markers = {lk: m for lk, m in zip(dict.fromkeys(links.tolist()), "o^sDvP*Xh<>", strict=False)}
    for i, part in enumerate(names):
        sel = parts == part
        ax.scatter(t[sel], k["separation_m"][sel], s=6, color=cmap(i % 10), label=part)
    for lk, m in markers.items():
        if lk:
            ax.scatter([], [], marker=m, color="black", s=14, label=f"robot: {lk}")
            sel = links == lk
            ax.scatter(t[sel][::25], k["separation_m"][sel][::25], marker=m, s=14, facecolors="none",
                       edgecolors="black", lw=0.5)
    if len(t):
        ax.axhline(0.0, color=FAIL_COLOUR, lw=0.8)
    ax.set_ylabel("separation [m]")
    ax.set_xlabel("simulated time [s]")
    ax.set_title("whole-body separation by closest body part (markers: robot link)", fontsize=9)
    if names:
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return save(fig, path)


def _nearest(samples: Sequence[TfSample] | Sequence[SceneSample], t: float):
    if not samples:
        return None
    times = np.array([s.t for s in samples])
    return samples[int(np.argmin(np.abs(times - t)))]


def top_view(log: RunLog, snapshots: Sequence[dict[str, Any]], task_ids: Sequence[str], path: Path) -> Path:
    """Top-view (x-y) snapshots of chosen rounds: tasks by state, robot arm, tool, hand, predicted stand-by.

    Args:
        snapshots: ``{round, t_s, decision, predicted_human}`` per panel (the planner's view at that round).
        task_ids: task ids in the order of the ``/scene`` task spheres.
    """
    n = max(len(snapshots), 1)
    cols = min(n, 4)
    rows_ = math.ceil(n / cols)
    all_pts = [p for s in log.scene[:1] for p in s.task_positions]
    all_pts += [s.frames[f] for s in log.tf[:: max(1, len(log.tf) // 200)] for f in ("hand", "tcp") if f in s.frames]
    if all_pts:
        xy = np.array(all_pts)[:, :2]
        lo, hi = xy.min(axis=0) - 0.08, xy.max(axis=0) + 0.08
    else:
        lo, hi = np.array([0.0, -0.5]), np.array([1.0, 0.5])
    aspect = float((hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-6))
    panel_w = 3.4
    fig, axes = plt.subplots(rows_, cols, figsize=(panel_w * cols, (panel_w * min(aspect, 2.0) + 0.7) * rows_ + 0.3),
                             squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i >= len(snapshots):
            ax.axis("off")
            continue
        snap = snapshots[i]
        t = snap["t_s"]
        scene = _nearest(log.scene, t)
        tf = _nearest(log.tf, t)
        if scene is not None:
            for j, (p, st) in enumerate(zip(scene.task_positions, scene.task_states, strict=False)):
                ax.plot(p[0], p[1], "o", color=STATE_COLOURS.get(st, "#333333"), ms=7, mec="black", mew=0.4)
                if j < len(task_ids):
                    ax.annotate(task_ids[j], (p[0], p[1]), xytext=(4, 4), textcoords="offset points", fontsize=7)
        if tf is not None:
            links = [v for k_, v in tf.frames.items() if k_ not in ("tcp", "hand")]
            if links:
                arm = np.array(links + ([tf.frames["tcp"]] if "tcp" in tf.frames else []))
                ax.plot(arm[:, 0], arm[:, 1], "-", color=WORKER_COLOURS["robot"], lw=2.5, alpha=0.6)
            if "tcp" in tf.frames:
                p = tf.frames["tcp"]
                ax.plot(p[0], p[1], "s", color=WORKER_COLOURS["robot"], ms=7, label="tool")
            if "hand" in tf.frames:
                p = tf.frames["hand"]
                ax.plot(p[0], p[1], "o", color=WORKER_COLOURS["human"], ms=8, label="hand")
                sr = scene.safety_range_m if scene is not None else None
                if sr:
                    ax.add_patch(Circle((p[0], p[1]), sr, color=WORKER_COLOURS["human"], alpha=0.15))
        pred = snap.get("predicted_human")
        if pred:
            ax.plot(pred[0], pred[1], "x", color="black", ms=8, mew=2, label="predicted stand-by")
        dec = ", ".join(f"{a['task']}->{a['worker'][0].upper()}" for a in snap.get("decision", [])) or "wait"
        ax.set_title(f"round {snap['round']}  t={t:.1f} s\n{dec}", fontsize=8)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=6, loc="lower left")
    fig.suptitle("top view (x right, y up, metres); tasks: black pending, blue active, grey done, red failed",
                 fontsize=8)
    fig.tight_layout()
    return save(fig, path)


def can_traffic(counts: dict[str, int], path: Path) -> Path:
    """Horizontal bars: frames per CAN message name and direction."""
    labels = list(counts) or ["(no frames)"]
    values = [counts[k] for k in counts] or [0]
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(labels) + 1.0))
    ax.barh(labels, values, color=WORKER_COLOURS["robot"])
    for y, v in enumerate(values):
        ax.text(v, y, f" {v}", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("frames")
    ax.grid(axis="x", alpha=0.3)
    return save(fig, path)


def bars(labels: Sequence[str], series: dict[str, Sequence[float | None]], path: Path) -> Path:
    """One small bar chart per KPI across runs (``twin compare``)."""
    keys = list(series)
    cols = min(len(keys), 3) or 1
    rows_ = max(1, math.ceil(len(keys) / cols))
    fig, axes = plt.subplots(rows_, cols, figsize=(4.2 * cols, 0.3 * len(labels) + 2.6 * rows_), squeeze=False)
    y = np.arange(len(labels))
    for i, ax in enumerate(axes.flat):
        if i >= len(keys):
            ax.axis("off")
            continue
        vals = [np.nan if v is None else float(v) for v in series[keys[i]]]
        ax.barh(y, vals, color=WORKER_COLOURS["robot"])
        ax.set_yticks(y, labels if i % cols == 0 else [""] * len(labels), fontsize=7)
        ax.invert_yaxis()
        ax.set_title(keys[i], fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return save(fig, path)
