"""Terminal views shared by commands: the evaluation table of a kinematic-evaluator run."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

console = Console()


def print_evaluation(product, res, title: str) -> None:
    """The sequence table, T, S and the violations of a kinematic-evaluator run."""
    table = Table(title=title)
    for col in ("#", "task", "name", "worker", "start s", "end s", "outcome"):
        table.add_column(col)
    for i, a in enumerate(res.assignments, 1):
        table.add_row(str(i), a["task"], product.task(a["task"]).name, a["worker"], f"{a['start_s']:.2f}",
                      f"{a['end_s']:.2f}", a["outcome"])
    console.print(table)
    console.print(f"makespan T = {res.makespan_s:.2f} s   safety index S = {res.safety_index:.4f}   "
                  f"min separation = {res.min_separation_m:.3f} m   violations = {len(res.violations)}")
    for v in res.violations:
        console.print(f"  [red]violation[/red] {v.kind.value} at {v.t:.2f} s: task {v.task} "
                      f"{v.worker}: {v.detail}")
