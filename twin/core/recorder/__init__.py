"""Recorders: sinks that listen to the run's one event stream.

A sink has ``start(meta)``, ``event(t, record)``, ``can(frame)``,
``frame(frame)`` and ``close()``; ``close`` always leaves a readable file,
whether the run finished, was interrupted or raised.

Sinks are found by name in a registry fed by the entry-point group
``hrc_twin.sinks`` (built-ins: ``mcap``, ``rerun``). An entry point names a
callable ``(out_dir, context) -> Sink`` with a :class:`SinkContext`; it is
imported only when a run asks for that sink.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from planner.plugins import discovered, load
from twin.core.events import CanFrame, Frame, Record


class Sink(Protocol):
    def start(self, meta: dict[str, Any]) -> None: ...

    def event(self, t: float, record: Record) -> None: ...

    def can(self, frame: CanFrame) -> None: ...

    def frame(self, frame: Frame) -> None: ...

    def human(self, t: float, outputs: dict[str, float]) -> None: ...

    def kpi(self, t: float, values: dict[str, Any]) -> None: ...

    def close(self) -> None: ...


class Recorder:
    """Fans every record out to all sinks; closes each one even if another fails."""

    def __init__(self, sinks: list[Sink]):
        self.sinks = sinks

    def start(self, meta: dict[str, Any]) -> None:
        for s in self.sinks:
            s.start(meta)

    def event(self, t: float, record: Record) -> None:
        for s in self.sinks:
            s.event(t, record)

    def can(self, frame: CanFrame) -> None:
        for s in self.sinks:
            s.can(frame)

    def frame(self, frame: Frame) -> None:
        for s in self.sinks:
            s.frame(frame)

    def human(self, t: float, outputs: dict[str, float]) -> None:
        for s in self.sinks:
            s.human(t, outputs)

    def kpi(self, t: float, values: dict[str, Any]) -> None:
        for s in self.sinks:
            s.kpi(t, values)

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        for s in self.sinks:
            if hasattr(s, "metadata"):
                s.metadata(name, data)

    def close(self) -> None:
        errors = []
        for s in self.sinks:
            try:
                s.close()
            except Exception as exc:  # noqa: BLE001 - every sink must get its close()
                errors.append(exc)
        if errors:
            raise errors[0]


GROUP = "hrc_twin.sinks"
BUILTIN: dict[str, str] = {
    "mcap": "twin.core.recorder:_make_mcap",
    "rerun": "twin.core.recorder:_make_rerun",
}


class SinkError(ValueError):
    """Unknown sink name or a sink plugin that fails to load."""


@dataclass(frozen=True)
class SinkContext:
    """What a sink may need to set itself up: the run's id, the product's task points, the robot's URDF."""

    run_id: str
    task_positions: dict[str, tuple[float, float, float]]
    urdf: Path | None = None
    serve: Any = None  # a live run's Rerun server address (twin.live), else None
    scenery: Any = None  # static boxes of the cell (table, fixture...) for viewers
    robot_base: Any = None
    body_radii: Any = None  # the operator's capsule radii (m), twin.core.body.CAPSULES order


def available_sinks() -> list[str]:
    return sorted(discovered(GROUP, BUILTIN))


def make_sink(name: str, out_dir: Path, context: SinkContext) -> Sink:
    factory = load(GROUP, name, BUILTIN, "sink", SinkError)
    return factory(Path(out_dir), context)


def _make_mcap(out_dir: Path, ctx: SinkContext) -> Sink:
    from twin.core.recorder.mcap_sink import McapSink

    return McapSink(out_dir / "run.mcap", ctx.task_positions, body_radii=ctx.body_radii)


def _make_rerun(out_dir: Path, ctx: SinkContext) -> Sink:
    from twin.core.recorder.rerun_sink import RerunSink

    return RerunSink(out_dir / "run.rrd", ctx.run_id, ctx.task_positions, ctx.urdf, serve=ctx.serve,
                     scenery=ctx.scenery, robot_base=ctx.robot_base if ctx.robot_base is not None else (0.0, 0.0, 0.0),
                     body_radii=ctx.body_radii)
