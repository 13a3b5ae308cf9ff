"""Errors of the twin: the project's root (``HrcTwinError``, ``UserError``) and the CLI's usage error.

Library modules raise these (or their own subclasses of ``UserError``) and never import ``twin.cli``;
``twin.cli.main`` turns any ``UserError`` into ``twin: <line>`` on stderr and exit status 2.
"""

from __future__ import annotations

from typing import NoReturn

from hrc_errors import HrcTwinError, UserError


class UsageError(UserError):
    """A bad option or option combination, found by a command or a library function."""


def fail(msg: str) -> NoReturn:
    """Refuse bad input with one line (exit 2 at the command line)."""
    raise UsageError(msg)


__all__ = ["HrcTwinError", "UserError", "UsageError", "fail"]
