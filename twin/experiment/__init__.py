"""Sweeps at scale: ``twin experiment SWEEP.toml``.

A sweep file (``twin.experiment.sweep``) names a grid of planners x
scenarios x seeds x parameters; every grid point is an *episode*, a
co-simulated twin run (or, with ``engine = "evaluator"``, a kinematic
evaluator run) that writes its bundle to ``logs/<sweep>/<episode>/``
(``twin.experiment.episode``). Episodes run on a local process pool or on Ray
(``twin.experiment.backends``); finished ones are skipped, so an interrupted
sweep resumes where it stopped. The results table (CSV, Parquet) and KPI
plots per planner (``twin.experiment.results``) are rebuilt from the
bundles at the end of every invocation.
"""

from __future__ import annotations

from twin.experiment.backends import RAY_HINT, BackendError
from twin.experiment.results import WALL_CLOCK_COLUMNS, deterministic_columns
from twin.experiment.runner import SweepReport, run_sweep
from twin.experiment.sweep import Episode, Sweep, SweepError, load_sweep

__all__ = ["RAY_HINT", "WALL_CLOCK_COLUMNS", "BackendError", "Episode", "Sweep", "SweepError", "SweepReport",
           "deterministic_columns", "load_sweep", "run_sweep"]
