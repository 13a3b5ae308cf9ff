"""Script front of ``twin.perf.evaluator`` (the figures live in the product; ``twin bench --all`` reports them)."""

from twin.perf.evaluator import *  # noqa: F403
from twin.perf.evaluator import main

if __name__ == "__main__":
    raise SystemExit(main())
