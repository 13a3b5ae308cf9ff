"""The twin's components, each a small system the master steps only when it has something to do.

``human`` (the FMU), ``robot`` (MuJoCo cell, executor and motion), ``screwdriver`` (the CAN link),
``safety`` (the SSM monitor and the safety range in force), ``round`` (planner and predictor),
``recording`` (the sinks' payloads and rates), ``liveness`` (watchdog, step-aside, deadlock) and the task
``ledger``. A component that can rest answers ``quiet_until()``, the simulated time before which stepping it
would change nothing (``None`` when its next macro step matters), and ``next_step(n)``, that time as the first
macro step it needs. Each reads its inputs and sends its events along the wires :mod:`twin.core.diagram` binds
(``bind(u, send)``) and keeps its run state in the run's Context (:func:`twin.core.context.run_state`); the
master loop (:class:`twin.core.master.Master`) steps them in a fixed order and skips to the earliest of their
steps.
"""

from twin.core.components.clock import clock, first_step_reaching

__all__ = ["clock", "first_step_reaching"]
