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

    Optional: ``snapshot() -> state`` and ``restore(state)``, the planner's run
    state, so that the twin can fork a run (``twin whatif``, a planner that
    looks ahead). The state may hold the product and the predictor: the twin
    shares them and deep-copies the rest. A planner without them runs as
    before, but a fork of a run that needs it is refused.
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
    should show and pick from a Pareto front (see ``twin.apps.front``). Rules of the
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

    # Attributes that reset() derives from the product alone (tables, memo caches): right for any state of
    # the run, so a snapshot leaves them out and a restore keeps the planner's own.
    snapshot_skip: tuple[str, ...] = ()

    def snapshot(self) -> dict[str, Any]:
        """Everything the planner knows of the run (its attributes but ``snapshot_skip``); the twin copies it
        deeply."""
        return {k: v for k, v in vars(self).items() if k not in self.snapshot_skip}

    def restore(self, state: Mapping[str, Any]) -> None:
        for k in [k for k in vars(self) if k not in state and k not in self.snapshot_skip]:
            delattr(self, k)
        vars(self).update(state)


def can_fork(planner: object) -> bool:
    """Whether a planner offers ``snapshot``/``restore`` (a fork of the twin needs both)."""
    return callable(getattr(planner, "snapshot", None)) and callable(getattr(planner, "restore", None))


def excluded_tasks(planner: object) -> frozenset[str]:
    """Tasks a selective planner declares it leaves out (``excluded_tasks()``, 002), none for the others."""
    fn = getattr(planner, "excluded_tasks", None)
    return frozenset(fn()) if fn is not None else frozenset()
