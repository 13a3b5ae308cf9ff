"""Entry-point discovery shared by the planner, predictor and sink registries.

Reading the installed distributions' metadata costs ~13 ms per group on a
plain venv, and a sweep builds a twin (planner, predictor, sinks) per
episode: each group is read once per process. ``refresh()`` forgets what was
read (a process that installs a plugin while it runs).
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from importlib.metadata import entry_points


@cache
def _group(group: str) -> tuple[tuple[str, str], ...]:
    return tuple((ep.name, ep.value) for ep in entry_points(group=group))


def discovered(group: str, builtin: Mapping[str, str]) -> dict[str, str]:
    """``builtin`` ids and targets, overridden and extended by the entry points of ``group``."""
    found = dict(builtin)
    found.update(_group(group))
    return found


def refresh() -> None:
    _group.cache_clear()
