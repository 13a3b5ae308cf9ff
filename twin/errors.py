"""Errors of the twin: the project's root (``HrcTwinError``, ``UserError``), the CLI's usage error and the twin's
own (``TwinError``: a run that cannot start).

Library modules raise these (or their own subclasses of ``UserError``) and never import ``twin.cli``;
``twin.cli.main`` turns any ``UserError`` into ``twin: <line>`` on stderr and exit status 2.
"""

from __future__ import annotations

from typing import NoReturn

from hrc_errors import HrcTwinError, UserError


class UsageError(UserError):
    """A bad option or option combination, found by a command or a library function."""


class TwinError(UserError):
    """A run cannot start (bad scenario for the cell, unreachable task, no emulator...)."""


def fail(msg: str) -> NoReturn:
    """Refuse bad input with one line (exit 2 at the command line)."""
    raise UsageError(msg)


__all__ = ["HrcTwinError", "TwinError", "UserError", "UsageError", "fail"]
