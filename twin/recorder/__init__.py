"""Recorders: sinks that listen to the run's one event stream.

A sink has ``start(meta)``, ``event(t, record)``, ``can(frame)``,
``frame(frame)`` and ``close()``; ``close`` always leaves a readable file,
whether the run finished, was interrupted or raised.
"""

from __future__ import annotations

from typing import Any, Protocol

from twin.events import CanFrame, Frame, Record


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
