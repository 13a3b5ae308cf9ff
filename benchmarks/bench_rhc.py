"""Script front of ``twin.perf.rhc`` (the figures live in the product; ``twin bench --all`` reports them)."""

from twin.perf.rhc import *  # noqa: F403
from twin.perf.rhc import main

if __name__ == "__main__":
    raise SystemExit(main())
