"""The one error root of hrc-twin, importable from every room (it imports nothing of the project).

``HrcTwinError`` is the root; ``UserError`` below it is bad input: a file, a field or an option the
user can fix. ``twin`` prints a ``UserError`` as ``twin: <line>`` on stderr and exits 2, in one place
(``twin.cli.main``). Every other exception is a bug and keeps its traceback.

planner/ and drivers/ may not import twin/ (the doors open inward), so the root lives here, in a
package of its own; ``twin.errors`` re-exports it.
"""

from __future__ import annotations


class HrcTwinError(Exception):
    """Root of every error the project raises on purpose."""


class UserError(HrcTwinError):
    """Bad input: the message is one or more lines, each a complete ``file/field/problem``."""

    def lines(self) -> list[str]:
        problems = getattr(self, "problems", None)
        if problems:
            return [str(p) for p in problems]
        text = str(self) or type(self).__name__
        return [" ".join(text.split())]  # one line, whatever the message held


__all__ = ["HrcTwinError", "UserError"]
