"""The ``twin`` console script: interrupt-safe from the first instant.

Importing the command line (typer, rich, numpy...) takes a moment; Ctrl-C or SIGTERM then must still
end with one line and status 130, not a traceback. Nothing has been written at that point.
"""

from __future__ import annotations

import signal
import sys


def _interrupt(signum, frame) -> None:  # noqa: ARG001
    raise KeyboardInterrupt


def main() -> int:
    try:
        signal.signal(signal.SIGTERM, _interrupt)
        from twin.cli import main as cli_main
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return 130
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
