"""Fixtures for the screwdriver tests."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from sd_harness import Cell, make_cell


@pytest.fixture
def cell_factory() -> Iterator[Callable[..., Cell]]:
    cells: list[Cell] = []

    def factory(*args, **kw) -> Cell:
        c = make_cell(*args, **kw)
        cells.append(c)
        return c

    yield factory
    for c in cells:
        c.close()
