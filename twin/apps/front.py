"""Human on the loop (002 Sec. II, HotL): show a planner's Pareto front, let the expert pick, run the pick.

``twin plan --planner mohgwo-v1`` ends up here (any planner class with
``produces_front = True`` whose ``reset`` leaves a ``front`` of
:class:`planner.mohgwo.front.Member`). The front is printed as a table and
drawn as pairwise scatter plots of f1 (profit), f2 (cost), f3 (time); on a
product with AND/OR alternatives it is 002's selective front (Eq. 7: the
expert also decides which parts are worth recovering). The plan
is chosen by ``--pick K`` (an index of this front), ``--pick 1R-2H-4R...`` (a
plan by content, the same plan whatever the seed), ``--pick balanced``, by
``--prefer profit=..,cost=..,time=..``, at a prompt when a terminal is
attached, or else by the expert rule of :mod:`planner.mohgwo.pick` (002 Sec.
IV: the best benefit-cost trade-off f1 / f2). The chosen plan is then followed by
``fixed-plan-v1`` in the kinematic evaluator, on the product restricted to
the plan's tasks (excluded alternatives are not part of what is
disassembled). With ``--out DIR``: ``front.png``, ``front.json`` and
``plan.json`` (the plan file ``twin run --plan`` and ``fixed-plan-v1`` read).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from twin.apps.show import print_evaluation
from twin.errors import fail

console = Console()
DEFAULT_DIR = Path("logs") / "plan"


def front_table(members: Sequence[Any], chosen: int | None, title: str) -> Table:
    table = Table(title=title)
    for col in ("K", "profit f1", "cost f2", "time f3", "tasks", "plan (R robot, H human)", ""):
        table.add_column(col, overflow="fold")
    for k, m in enumerate(members):
        table.add_row(str(k), f"{m.profit:.2f}", f"{m.cost:.2f}", f"{m.time:.2f}", str(len(m.sequence)), m.label(),
                      "<- chosen" if k == chosen else "")
    return table


def front_png(members: Sequence[Any], chosen: int | None, path: Path, title: str) -> Path:
    """Pairwise scatter plots of (f1, f2, f3); the chosen plan ringed, every point numbered."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("profit f1 (max)", "cost f2 (min)", "time f3 (min)")
    vals = [[m.profit for m in members], [m.cost for m in members], [m.time for m in members]]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        ax.scatter(vals[i], vals[j], s=28, color="tab:blue", label="front")
        for k in range(len(members)):
            ax.annotate(str(k), (vals[i][k], vals[j][k]), textcoords="offset points", xytext=(3, 3), fontsize=7)
        if chosen is not None:
            ax.scatter([vals[i][chosen]], [vals[j][chosen]], s=160, facecolors="none", edgecolors="tab:red",
                       linewidths=2, label=f"chosen K={chosen}")
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _prompt(n: int, default: int) -> int:
    while True:
        try:
            text = input(f"pick a plan 0..{n - 1} [Enter = {default}]: ").strip()
        except EOFError:
            return default
        if not text:
            return default
        if text.isdigit() and 0 <= int(text) < n:
            return int(text)
        print(f"  expected a number 0..{n - 1}")


def plan_front(sc, planner_id: str, *, seed: int, config: dict, pick: int | str | None, prefer: str | None,
               out: Path | None, as_json: bool, failures: bool) -> None:
    """Solve, show, pick, write and execute; see the module docstring."""
    from planner import plan_file
    from planner.evaluator import evaluate
    from planner.fixed_plan import FixedPlanPlanner
    from planner.mohgwo.model import check_ratings, restrict
    from planner.mohgwo.pick import PickError, parse_prefer
    from planner.mohgwo.pick import pick as pick_plan
    from planner.registry import load_class

    product = sc.product
    problems = check_ratings(product)
    if problems:
        fail(f"{sc.path.name}: {problems[0]}")
    weights = None
    if prefer is not None:
        try:
            weights = parse_prefer(prefer)
        except PickError as exc:
            fail(str(exc))
    planner = load_class(planner_id)()
    # The expert on the loop decides what to recover: on a product with AND/OR alternatives the front is
    # 002's selective one (Eq. 7); without alternatives every task is needed anyway.
    selective = any(t.exclusive_with for t in product.tasks)
    planner.reset(product, {"seed": seed, "selective": selective, **config})
    front = getattr(planner, "front", None)
    if front is None or not getattr(front, "members", None):
        fail(f"planner {planner_id!r} produced no front for {sc.name}")
    members = front.members
    objectives = [m.objectives for m in members]
    try:
        k, rule = pick_plan(objectives, pick, weights, [m.sequence for m in members])
    except PickError as exc:
        fail(str(exc))
    title = (f"{sc.name} / {planner_id} / seed {seed}: {'selective ' if selective else ''}Pareto front "
             f"({len(members)} plans)")
    if pick is None and weights is None and not as_json and sys.stdin.isatty():
        console.print(front_table(members, k, title))
        k, rule = _prompt(len(members), k), "interactive"
    chosen = members[k]
    from twin.core.runfolder import safe_name

    target = Path(out) if out is not None else DEFAULT_DIR / safe_name(f"{sc.name}_{planner_id}_seed{seed}")
    png = front_png(members, k, target / "front.png", title)
    provenance = {"scenario": sc.name, "planner": planner_id, "seed": seed, "budget": front.budget_json(),
                  "settings": dict(front.settings)}
    pick_info = {"rule": rule, "index": k, "weights": weights}
    plan = plan_file.to_json(chosen.sequence, scenario=sc.name, planner=planner_id, seed=seed,
                             budget=front.budget_json(), pick=pick_info,
                             objectives={"profit": chosen.profit, "cost": chosen.cost, "time": chosen.time},
                             excluded=chosen.excluded, vectors=chosen.vectors)
    written = [png]
    if out is not None:
        front_doc = {**provenance, "objectives": ["profit", "cost", "time"], "chosen": k, "pick": pick_info,
                     "members": [m.to_json() for m in members]}
        (target / "front.json").write_text(json.dumps(front_doc, indent=2) + "\n", encoding="utf-8")
        plan_file.write(target / "plan.json", plan)
        written += [target / "front.json", target / "plan.json"]
    # Execute the chosen plan as a plan file would be followed.
    executed = restrict(product, [t for t, _ in chosen.sequence])
    follower = FixedPlanPlanner()
    follower.reset(executed, {**dict(front.settings), "seed": seed, "plan": plan})
    res = evaluate(executed, follower, planner_id=planner_id, seed=seed, failures=failures)
    if as_json:
        doc = res.to_json()
        doc["scenario"] = sc.name
        doc["front"] = [m.to_json() for m in members]
        doc["chosen"] = k
        doc["pick"] = pick_info
        doc["excluded"] = list(chosen.excluded)
        doc["files"] = [str(p) for p in written]
        print(json.dumps(doc, indent=2))
        return
    console.print(front_table(members, k, title))
    console.print(f"chosen K = {k} ({rule}): {chosen.label()}   profit {chosen.profit:.2f}   cost {chosen.cost:.2f}"
                  f"   time {chosen.time:.2f} s" + (f"   excluded {','.join(chosen.excluded)}" if chosen.excluded else ""))
    print_evaluation(product, res, f"{sc.name} / {planner_id} / seed {seed} / plan K={k}")
    for p in written:
        console.print(f"wrote {p}")
