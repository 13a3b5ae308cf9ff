"""The ``twin`` console script (and ``python -m twin``): interrupt-safe from the first instant.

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
    code = cli_main()
    # The command is over (its run folder in place): a late Ctrl-C or SIGTERM while the interpreter shuts down
    # (buses, threads) must not turn a finished command into a traceback or another exit status.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(main())
