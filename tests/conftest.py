"""Suite-wide set-up: the checkout's human-motion FMU, built before collection (some modules read it at import).

A run never builds the FMU (``twin.core.components.human.fmu_path`` only finds it); the suite builds it here, as ``make fmu``
does, so that ``pytest`` on a fresh clone or after an edit of ``fmus/human_motion/`` tests the current sources.
The build is a no-op when the sources are unchanged.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest


def pytest_configure(config) -> None:  # noqa: ANN001 - pytest hook
    from fmus import build

    try:
        build.build(quiet=True)
    except build.BuildError as exc:  # the FMU tests then fail with fmu_path()'s reason
        print(f"tests/conftest.py: cannot build the FMU: {exc}", file=sys.stderr)


@pytest.fixture(scope="session")
def built_fmu() -> Path:
    """The human-motion FMU a run finds (``twin.core.components.human.fmu_path``); the test skips, with fmu_path()'s reason,
    where none is built."""
    from twin.core.components.human import HumanFMUError, fmu_path

    try:
        return fmu_path()
    except HumanFMUError as exc:
        pytest.skip(str(exc))
