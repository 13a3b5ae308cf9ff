"""Choosing one plan from a Pareto front: the expert's rule, by content, by index, by preference weights.

* ``expert`` (the default): 002 Sec. IV, "Experts select the most suitable
  disassembly plan from the Pareto front to make a good trade-off among
  recycle benefit, disassembly cost, and operator ergonomics". The three
  named criteria are f1 (recycle benefit, Eq. 3) and f2 (disassembly cost,
  Eq. 4, whose human term carries the ergonomics Q_hj); time f3 is not among
  them. Read as the benefit-cost trade-off: the member with the largest
  benefit per unit cost ``f1 / f2``; ties go to the shorter time f3.
* ``plan``: the member whose content is the given plan, written as
  ``twin plan`` prints it (``1R-2H-4R-10H-12H-13H``: task ids with R(obot) /
  H(uman); ``-``, ``,`` or spaces between steps, case-insensitive). Unlike an
  index it names the same plan whatever the seed and the front's size.

The other rules work on the front normalised per objective to [0, 1] with 0
the best value (profit is maximised, cost and time minimised), so weights are
comparable across objectives whatever their units.

* ``balanced`` (a knee choice, ``--pick balanced``): the member nearest, in
  the normalised space, to the ideal point (0, 0, 0). On a selective front
  (002 Eq. 7) it favours the short plans, whose cost and time are near 0.
* ``prefer``: the smallest weighted sum ``w_p n_profit + w_c n_cost + w_t
  n_time`` of the normalised objectives; weights need not sum to one.
* ``index``: the K-th member of the front in its stable display order
  (profit descending, then cost, then time ascending).

Ties go to the lower index, so a choice is deterministic.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from hrc_errors import UserError

OBJECTIVES = ("profit", "cost", "time")
RULES = ("expert", "balanced")


class PickError(UserError, ValueError):
    """A pick index or preference string that cannot be used."""


def parse_prefer(text: str | Mapping[str, float]) -> dict[str, float]:
    """``"profit=1,cost=0.5,time=2"`` (or a mapping) -> weights; unnamed objectives weigh 0."""
    if isinstance(text, Mapping):
        items = [(str(k), v) for k, v in text.items()]
    else:
        items = []
        for part in str(text).split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise PickError(f"--prefer: expected NAME=WEIGHT, got {part.strip()!r}")
            k, v = part.split("=", 1)
            items.append((k.strip(), v.strip()))
    weights = {k: 0.0 for k in OBJECTIVES}
    for k, v in items:
        if k not in OBJECTIVES:
            raise PickError(f"--prefer: unknown objective {k!r} (expected {', '.join(OBJECTIVES)})")
        try:
            w = float(v)
        except (TypeError, ValueError):
            raise PickError(f"--prefer: {k}: expected a number, got {v!r}") from None
        if not np.isfinite(w) or w < 0:
            raise PickError(f"--prefer: {k}: weight must be a finite number >= 0, got {v!r}")
        weights[k] = w
    if sum(weights.values()) <= 0:
        raise PickError("--prefer: at least one weight must be > 0")
    return weights


def normalised(objectives: Sequence[Sequence[float]]) -> np.ndarray:
    """(n, 3) array of (profit, cost, time) -> [0, 1] per column, 0 = best."""
    f = np.asarray(objectives, dtype=float).reshape(-1, 3).copy()
    f[:, 0] = -f[:, 0]
    lo, hi = f.min(axis=0), f.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return (f - lo) / span


def parse_plan(text: str) -> tuple[tuple[str, str], ...]:
    """``"1R-2H-4R"`` -> ``(("1", "robot"), ("2", "human"), ("4", "robot"))``."""
    steps = [s for s in str(text).replace(",", " ").replace("-", " ").split() if s]
    out = []
    for s in steps:
        who = s[-1:].upper()
        if len(s) < 2 or who not in ("R", "H"):
            raise PickError(f"--pick: {text!r}: expected K, a rule ({', '.join(RULES)}) or a plan such as "
                            f"1R-2H-4R (task id then R or H), got step {s!r}")
        out.append((s[:-1], "robot" if who == "R" else "human"))
    if not out:
        raise PickError("--pick: empty plan")
    return tuple(out)


def expert_choice(objectives: Sequence[Sequence[float]]) -> int:
    """002 Sec. IV (see the module docstring): the largest f1 / f2, then the smallest f3, then the lower index."""
    f = np.asarray(objectives, dtype=float).reshape(-1, 3)
    ratio = f[:, 0] / np.maximum(f[:, 1], 1e-12)
    return min(range(len(f)), key=lambda i: (-round(float(ratio[i]), 12), float(f[i, 2]), i))


def pick(objectives: Sequence[Sequence[float]], index: int | str | None = None,
         prefer: str | Mapping[str, float] | None = None,
         plans: Sequence[Sequence[tuple[str, str]]] | None = None) -> tuple[int, str]:
    """Index into ``objectives`` and the rule used (``index``, ``plan``, ``prefer``, ``expert`` or ``balanced``).

    ``index`` is a front index, a rule name, or a plan by content (then ``plans``, the members'
    sequences of (task, worker), must be given).
    """
    n = len(objectives)
    if n == 0:
        raise PickError("the front is empty")
    rule = "expert"
    if isinstance(index, str):
        text = index.strip()
        if text.lower() in RULES:
            rule, index = text.lower(), None
        elif text.isdigit():
            index = int(text)
        else:
            want = parse_plan(text)
            if plans is None:
                raise PickError("--pick: a plan by content needs the front's plans")
            for k, seq in enumerate(plans):
                if tuple((str(t), str(w)) for t, w in seq) == want:
                    return k, "plan"
            label = "-".join(f"{t}{'R' if w == 'robot' else 'H'}" for t, w in want)
            raise PickError(f"--pick: plan {label} is not on this front ({n} plans); "
                            "see the front table for the plans it has")
    if index is not None:
        if isinstance(index, bool) or not 0 <= int(index) < n:
            raise PickError(f"--pick: {index} is out of range (the front has {n} plans, 0..{n - 1})")
        return int(index), "index"
    if prefer is not None:
        w = parse_prefer(prefer)
        score = normalised(objectives) @ np.array([w[k] for k in OBJECTIVES])
        return int(np.argmin(score)), "prefer"
    if rule == "balanced":
        return int(np.argmin(np.linalg.norm(normalised(objectives), axis=1))), "balanced"
    return expert_choice(objectives), "expert"
