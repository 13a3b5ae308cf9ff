"""Script front of ``twin.perf.fmu`` (the figures live in the product; ``twin bench --all`` reports them)."""

from twin.perf.fmu import *  # noqa: F403
from twin.perf.fmu import main

if __name__ == "__main__":
    raise SystemExit(main())
