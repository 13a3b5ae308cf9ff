"""The master's clock: an integer macro-step counter ``n`` with ``t = n * h``."""

from __future__ import annotations

import math

NEVER = 1 << 62


def clock(n: int, h: float) -> float:
    """Simulated time of step ``n``: from the integer counter, rounded to the nanosecond so that logged
    times read as the grid they are (0.29 s, not 0.29000000000000004 s)."""
    return round(n * h, 9)


def first_step_reaching(t_event: float | None, n: int, h: float) -> int:
    """The first macro step (from ``n`` on) whose end reaches ``t_event``: a lower bound by 1e-6 of a
    step, so rounding can only make the master look one step early, never step past the event."""
    if t_event is None or not math.isfinite(t_event) or t_event > 1e29:
        return NEVER
    return max(n, int(math.ceil(t_event / h - 1e-6)) - 1)
