"""``check_planner``: a reusable conformance check for any registered planner (after Gymnasium's ``check_env``).

The conformance suite calls it for every built-in planner; a plugin author
calls it from their own tests (see ``planner/README.md``), with products of their own or
``twin.apps.generate.generated_products()``::

    def test_my_planner_conforms():
        check_planner("my-planner-v1", generated_products(), seeds=(0, 1))

For every product and seed the planner is made through the registry, reset
(``NotApplicable`` skips the pair and is reported), and run in the kinematic
evaluator. It must

* finish (``end_reason`` "finished": no deadlock, nothing blocked);
* break no rule of the cell (:data:`planner.rules.RULE_KINDS`: precedence,
  alternative, ability, out_of_range, hazardous_to_human, rusted_to_robot)
  and propose only what the rule book admits (no ``worker_busy``,
  ``not_in_pool``, ``blocked``, ``sequential``);
* keep the human's safety range (no ``separation``), unless its class says
  ``keeps_separation = False`` (e.g. ``nongame-v1``, 001 Sec. 5.1.2) -- then
  the breaches are counted in the report;
* do every task once, except AND/OR alternatives ruled out by what it did
  (002 Eq. 16) or tasks it declares excluded (``excluded_tasks()``), and
  never both alternatives of a pair;
* be deterministic: the same product and seed give the same assignments.

With ``failures=True`` robot attempts fail as the scenario's
``chance_of_failure`` says, so ``observe`` sees ``TaskFailed`` and
``TaskBlocked`` too.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from planner import rules
from planner.base import NotApplicable, Planner
from planner.domain import Product
from planner.evaluator import EvalResult, evaluate
from planner.registry import load_class
from planner.rules import ViolationKind

# What a planner may never propose: the rule kinds plus the admission kinds of a sloppy decision.
NEVER = rules.RULE_KINDS | {ViolationKind.WORKER_BUSY, ViolationKind.NOT_IN_POOL, ViolationKind.BLOCKED,
                            ViolationKind.SEQUENTIAL}


class PlannerCheckError(AssertionError):
    """A planner broke the contract; the message lists every problem, one per line."""


@dataclass
class CheckReport:
    planner: str
    runs: int = 0
    skipped: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    separation: int = 0
    violations: Counter = field(default_factory=Counter)
    end_reasons: Counter = field(default_factory=Counter)
    makespans: dict[tuple[str, int], float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems


def _make(planner_id: str, product: Product, seed: int, config: Mapping[str, Any] | None) -> Planner:
    cls = load_class(planner_id)
    cfg: dict[str, Any] = {"seed": seed}
    if hasattr(cls, "conformance_config"):
        cfg.update(cls.conformance_config(product, seed))
    cfg.update(config or {})
    planner = cls()
    for name in ("reset", "decide", "observe"):
        if not callable(getattr(planner, name, None)):
            raise PlannerCheckError(f"{planner_id}: has no {name}() (planner.base.Planner)")
    planner.reset(product, cfg)
    return planner


def _problems(planner_id: str, product: Product, planner: Planner, res: EvalResult, keeps_separation: bool) -> list[str]:
    where = f"{planner_id} on {product.name} seed {res.seed}"
    out = []
    if res.end_reason != "finished":
        out.append(f"{where}: ended {res.end_reason} ({len([a for a in res.assignments if a['outcome'] == 'done'])} "
                   f"of {len(product.tasks)} tasks done)")
    for v in res.violations:
        if v.kind in NEVER or (v.kind == ViolationKind.SEPARATION and keeps_separation):
            out.append(f"{where}: {v.kind.value} at {v.t:.2f} s: {v.task} -> {v.worker}: {v.detail}")
    done = [a["task"] for a in res.assignments if a["outcome"] == "done"]
    if len(done) != len(set(done)):
        out.append(f"{where}: a task was done twice: {sorted(t for t, n in Counter(done).items() if n > 1)}")
    started = [a["task"] for a in res.assignments]
    for i, a in enumerate(started):
        for b in started[i + 1:]:
            if a != b and rules.exclusive(product.task(a), product.task(b)):
                out.append(f"{where}: both alternatives {a} and {b} were started (002 Eq. 16)")
    fn = getattr(planner, "excluded_tasks", None)
    excluded = set(rules.unreachable(product, done)) | (set(fn()) if fn is not None else set())
    left = set(product.ids) - set(done) - excluded - set(res.blocked)
    if left and res.end_reason == "finished":
        out.append(f"{where}: tasks left undone: {sorted(left)}")
    return out


def check_planner(planner_id: str, products: Iterable[Product], seeds: Iterable[int] = (0, 1), *,
                  config: Mapping[str, Any] | None = None, failures: bool = False,
                  determinism: bool = True, raise_on_problem: bool = True) -> CheckReport:
    """Check ``planner_id`` on every product x seed (see the module docstring); raise
    :class:`PlannerCheckError` listing every problem, or return the report when all is well (or when
    ``raise_on_problem`` is False)."""
    report = CheckReport(planner_id)
    if getattr(load_class(planner_id), "needs_twin", False):
        report.skipped.append(f"{planner_id}: it plans only in the twin (needs_twin), not in the kinematic evaluator")
        return report
    keeps_separation = bool(getattr(load_class(planner_id), "keeps_separation", True))
    for product in products:
        for seed in seeds:
            try:
                planner = _make(planner_id, product, seed, config)
            except NotApplicable as exc:
                report.skipped.append(f"{product.name} seed {seed}: {exc}")
                continue
            res = evaluate(product, planner, planner_id=planner_id, seed=seed, failures=failures,
                           record_latency=False)
            report.runs += 1
            report.end_reasons[res.end_reason] += 1
            report.violations.update(v.kind.value for v in res.violations)
            report.separation += sum(v.kind == ViolationKind.SEPARATION for v in res.violations)
            report.makespans[(product.name, seed)] = res.makespan_s
            report.problems += _problems(planner_id, product, planner, res, keeps_separation)
            if determinism:
                again = evaluate(product, _make(planner_id, product, seed, config), planner_id=planner_id, seed=seed,
                                 failures=failures, record_latency=False)
                if again.assignments != res.assignments or again.makespan_s != res.makespan_s:
                    report.problems.append(f"{planner_id} on {product.name} seed {seed}: not deterministic "
                                           "(same product and seed, different assignments)")
    if report.problems and raise_on_problem:
        raise PlannerCheckError(f"{planner_id}: {len(report.problems)} problem(s):\n" + "\n".join(report.problems))
    return report
