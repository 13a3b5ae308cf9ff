"""Choosing one plan from a Pareto front: by index, by preference weights, or the balanced default.

All rules work on the front normalised per objective to [0, 1] with 0 the
best value (profit is maximised, cost and time minimised), so weights are
comparable across objectives whatever their units.

* ``balanced`` (the default, a knee choice): the member nearest, in the
  normalised space, to the ideal point (0, 0, 0). It is the usual "knee"
  stand-in for three objectives and never picks an extreme of a single
  objective unless that member is also closest to ideal.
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


def pick(objectives: Sequence[Sequence[float]], index: int | None = None,
         prefer: str | Mapping[str, float] | None = None) -> tuple[int, str]:
    """Index into ``objectives`` and the rule used (``index``, ``prefer`` or ``balanced``)."""
    n = len(objectives)
    if n == 0:
        raise PickError("the front is empty")
    if index is not None:
        if not 0 <= int(index) < n:
            raise PickError(f"--pick: {index} is out of range (the front has {n} plans, 0..{n - 1})")
        return int(index), "index"
    z = normalised(objectives)
    if prefer is not None:
        w = parse_prefer(prefer)
        score = z @ np.array([w[k] for k in OBJECTIVES])
        return int(np.argmin(score)), "prefer"
    return int(np.argmin(np.linalg.norm(z, axis=1))), "balanced"
