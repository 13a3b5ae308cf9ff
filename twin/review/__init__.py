"""Offline review of recorded runs: ``twin review``, ``twin compare``, ``twin view``.

``log`` reads a ``run.mcap``; ``kpis`` recomputes the summary KPIs from it;
``report`` writes the HTML + PNG review; ``compare`` puts runs side by side;
``notes`` keeps reviewer notes in a sidecar file; ``plots`` draws the figures.
Nothing here reads in-memory state of a run or its ``summary.json`` (except
``compare``, for sweep folders that have no MCAP).
"""

from twin.review.log import ReviewError, RunLog, read_run

__all__ = ["ReviewError", "RunLog", "read_run"]
