"""Entry-point discovery and loading shared by the planner, predictor and sink registries.

Like python-can's interfaces, a plugin is a ``"module:attr"`` string imported only when asked for
(:func:`load`), so a broken plugin never breaks the others and its failure names it.

Reading the installed distributions' metadata costs ~13 ms per group on a
plain venv, and a sweep builds a twin (planner, predictor, sinks) per
episode: each group is read once per process. ``refresh()`` forgets what was
read (a process that installs a plugin while it runs).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from functools import cache
from importlib.metadata import entry_points
from typing import Any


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


def load(group: str, name: str, builtin: Mapping[str, str], kind: str, error: type[Exception] = LookupError,
         order: Callable[[Iterable[str]], list[str]] = sorted) -> Any:
    """The object (class or factory) that ``name`` of ``group`` names, its module imported now.

    Args:
        group: The entry-point group (``hrc_twin.planners``...).
        name: The id asked for.
        builtin: The registry's own ids and targets, which the group's entry points override and extend.
        kind: What a plugin of the group is, in the messages (``planner``, ``predictor``, ``sink``).
        error: The registry's error class, raised with one line.
        order: How an unknown id's message lists the known ones (default: sorted).

    Raises:
        error: ``unknown <kind> 'x'; known: a, b`` for an id nobody provides, ``<kind> plugin 'x' (module:attr)
            failed to load: <why>`` for one whose import or attribute fails.
    """
    table = discovered(group, builtin)
    if name not in table:
        raise error(f"unknown {kind} {name!r}; known: {', '.join(order(table))}")
    target = table[name]
    module_name, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(module_name), attr)
    except Exception as exc:  # noqa: BLE001 - any plugin failure is reported by name
        raise error(f"{kind} plugin {name!r} ({target}) failed to load: {exc}") from exc
