"""The ``twin`` command line, and its console script.

Every command validates its input before doing work; bad input prints one
line per problem on stderr and exits with status 2, never a traceback.
The commands live in ``twin.commands`` (one module per group, each with
``register(app)``); this module imports nothing heavy at import time, so the
console script (:func:`console_main`) is interrupt-safe from the first
instant: Ctrl-C or SIGTERM while the command line loads (typer, rich,
numpy...) still ends with one line and status 130. Commands that belong to
heavier rooms (the co-simulation, training, review) import them lazily so
``twin --help`` stays fast.
"""

from __future__ import annotations

import signal
import sys
from typing import Any

from twin.errors import UserError

_APP: Any = None


def _make_app():
    import importlib
    import pkgutil

    import typer

    import twin.commands

    app = typer.Typer(
        add_completion=False,
        no_args_is_help=True,
        help="hrc-twin: digital twin of a human-robot collaborative disassembly cell.",
        pretty_exceptions_enable=False,
    )
    modules = [importlib.import_module(f"twin.commands.{m.name}") for m in pkgutil.iter_modules(twin.commands.__path__)]
    # The light commands (scenarios, validate, plan, planners) first, then the groups by name.
    for module in sorted(modules, key=lambda m: (getattr(m, "ORDER", 1), m.__name__)):
        if hasattr(module, "register"):
            module.register(app)
    return app


def __getattr__(name: str) -> Any:
    """``twin.cli.app``: the Typer app, built with its commands at first use."""
    global _APP
    if name == "app":
        if _APP is None:
            _APP = _make_app()
        return _APP
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def report(exc: UserError) -> None:
    """Bad input on stderr: ``twin: <line>`` per problem."""
    for line in exc.lines():
        print(f"twin: {line}", file=sys.stderr)


def _caused_by_interrupt(exc: BaseException | None) -> bool:
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def main(argv: list[str] | None = None) -> int:
    """Entry point: the one place where bad input becomes ``twin: <line>`` and exit status 2.

    Any other exception is a bug and keeps its traceback.
    """
    try:
        import typer

        # typer vendors its own click (typer._click) and raises its exceptions; plain click is not a dependency
        # of the package (an install without the ray extra has none).
        from typer._click.exceptions import ClickException

        app = __getattr__("app")
    except KeyboardInterrupt:  # while the command line loads: nothing has been written yet
        print("twin: interrupted", file=sys.stderr)
        return 130
    except ImportError as exc:
        if not _caused_by_interrupt(exc):
            raise
        print("twin: interrupted", file=sys.stderr)
        return 130
    try:
        rc = app(args=argv, standalone_mode=False)
    except UserError as exc:
        report(exc)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return 130
    except ImportError as exc:  # Ctrl-C inside a C extension's module init (mujoco) surfaces as an ImportError
        if not _caused_by_interrupt(exc):
            raise
        print("twin: interrupted", file=sys.stderr)
        return 130
    except typer.Abort:
        print("twin: aborted", file=sys.stderr)
        return 130
    except ClickException as exc:  # the CLI library's usage errors (bad option, missing argument)
        msg = " ".join(exc.format_message().split())
        ctx = getattr(exc, "ctx", None)
        where = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
        print(f"twin: {msg}{where}", file=sys.stderr)
        return int(exc.exit_code) or 2
    except BrokenPipeError:  # `twin ... | head`: the reader left; nothing more to say
        return 0
    # Without standalone mode the CLI library returns Ctrl-C (as 130) and Exit(n) as a value rather than exiting.
    rc = rc if isinstance(rc, int) else 0
    if rc == 130:
        print("twin: interrupted", file=sys.stderr)
    return rc


def _interrupt(signum, frame) -> None:  # noqa: ARG001
    raise KeyboardInterrupt


def console_main() -> int:
    """The ``twin`` console script: SIGTERM is an interrupt from the first instant, and the command line
    loads inside :func:`main`, so a signal while it loads ends with one line and 130 (nothing is written yet)."""
    try:
        signal.signal(signal.SIGTERM, _interrupt)
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return 130
    code = main()
    # The command is over (its run folder in place): a late Ctrl-C or SIGTERM while the interpreter shuts down
    # (buses, threads) must not turn a finished command into a traceback or another exit status.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(console_main())
