"""The planner contract: ``reset``, ``decide``, ``observe``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

from planner.domain import CellState, Decision, Event, Product


class NotApplicable(Exception):
    """Raised by ``reset`` when a planner cannot plan this product (e.g. data it needs is missing).

    The conformance suite skips such pairs with the message as the reason.
    """


@runtime_checkable
class Planner(Protocol):
    """A swappable task-allocation policy.

    ``reset`` receives the product and a configuration mapping (seed, weights,
    horizon, predictor...). ``decide`` is called whenever at least one worker
    is free and must assign only free workers to available, allowed tasks.
    ``observe`` receives outcomes (``TaskDone``/``TaskFailed``) so a planner
    can learn or re-plan.
    """

    id: str

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None: ...

    def decide(self, state: CellState) -> Decision: ...

    def observe(self, event: Event) -> None: ...


class PlannerBase:
    """Convenience base: stores product/config, ignores events.

    A planner class may define ``conformance_config(product, seed) -> dict``
    (classmethod) to give the conformance suite the configuration it needs
    (e.g. a fixed plan), and ``produces_front = True`` when ``twin plan``
    should show and pick from a Pareto front (see ``twin.front``). Rules of the
    cell (admission, safety range) are in :mod:`planner.rules`; a planner filters
    its options with them and :func:`planner.check.check_planner` checks it.
    """

    id = "base"
    produces_front = False
    # The human's safety range is kept between the two workers' tasks (001 Sec. 3.2 constraint 1);
    # a planner whose paper does not impose it (nongame-v1) says False and planner.check counts breaches.
    keeps_separation = True

    def __init__(self) -> None:
        self.product: Product | None = None
        self.config: dict[str, Any] = {}

    def reset(self, product: Product, config: Mapping[str, Any] | None = None) -> None:
        self.product = product
        self.config = dict(config or {})

    def decide(self, state: CellState) -> Decision:  # pragma: no cover - abstract
        raise NotImplementedError

    def observe(self, event: Event) -> None:
        return None
