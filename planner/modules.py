"""The module rule of 000: a module, once started, is finished before the next one starts.

000 Sec. V, Case Study II: "It is assumed that the workers tend to finish one
disassembly module (see Table III) before moving to the next." Read as an
admission rule: a module is *open* while some but not all of its tasks are
taken (done or under way); while a module is open, a task of another module
may not start. Tasks without a ``module`` are outside the rule (they neither
open a module nor wait for one). No module order is imposed: which module
comes next is the planner's choice (000 Case II rounds 1-14 take the actuator,
then the platter, then the chip module, a choice of the planner's costs).

The rule is off unless the cell asks for it (``CellSpec.finish_modules``,
``finish_modules = true`` in a scenario's ``[cell]``); then it is a rule of
the cell, checked by the rule book (:mod:`planner.rules`: admission kind
``module``, and ``available`` / ``startable`` for every planner). A planner
may also take ``config["finish_modules"] = true`` to plan by the rule in a
cell that does not enforce it (``false`` cannot lift a cell's rule). Pure
functions only, so the rule book and the planners' own search call the same
rule: :func:`module_allows` on task ids, :func:`module_masks` /
:func:`module_allows_mask` on the bit masks of a search.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from planner.domain import Product, Task


def finish_modules(product: Product, config: Mapping[str, Any] | None = None) -> bool:
    """Whether the module rule applies: the cell's rule, or the planner's ``finish_modules`` option."""
    value = (config or {}).get("finish_modules")
    if value is not None and not isinstance(value, bool):
        raise ValueError(f"config.finish_modules: expected true or false, got {value!r}")
    return bool(product.cell.finish_modules) or bool(value)


def open_modules(product: Product, taken: Iterable[str]) -> frozenset[str]:
    """Modules with some but not all of their tasks taken (done or under way)."""
    taken = set(taken)
    started: set[str] = set()
    unfinished: set[str] = set()
    for t in product.tasks:
        if not t.module:
            continue
        if t.id in taken:
            started.add(t.module)
        else:
            unfinished.add(t.module)
    return frozenset(started & unfinished)


def module_allows(task: Task, product: Product, taken: Iterable[str]) -> bool:
    """000 Sec. V, Case II: ``task`` may start unless another module is open."""
    if not task.module:
        return True
    return all(m == task.module for m in open_modules(product, taken))


def module_masks(product: Product) -> tuple[list[int], list[int]]:
    """Bit masks for a search over task indices: (the mask of each task's module, 0 when it has none;
    the distinct module masks)."""
    by_module: dict[str, int] = {}
    for i, t in enumerate(product.tasks):
        if t.module:
            by_module[t.module] = by_module.get(t.module, 0) | 1 << i
    per_task = [by_module.get(t.module, 0) if t.module else 0 for t in product.tasks]
    return per_task, list(by_module.values())


def module_allows_mask(own: int, masks: Iterable[int], taken: int) -> bool:
    """:func:`module_allows` on bit masks: ``own`` the task's module mask, ``taken`` the taken tasks."""
    if not own:
        return True
    for m in masks:
        if m != own and taken & m and m & ~taken:
            return False
    return True
