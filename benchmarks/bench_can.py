"""Script front of ``twin.perf.can`` (the figures live in the product; ``twin bench --all`` reports them)."""

from twin.perf.can import *  # noqa: F403
from twin.perf.can import main

if __name__ == "__main__":
    raise SystemExit(main())
