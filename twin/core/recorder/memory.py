"""A sink that keeps what it hears in memory: the recorder's position for a fork of the run.

A what-if replays a recorded run without files into a :class:`MemorySink`; where it forks, the calls so far
(:meth:`MemorySink.mark`) are the prefix the branch's own sinks hear first (:func:`replay`), so the branch's
run folder holds the whole timeline -- the recording's, then the branch's -- and opens like any other.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from twin.core.events import CanFrame, Frame, Record

# A record of one sink call: (method name, its arguments).
Call = tuple[str, tuple[Any, ...]]


class MemorySink:
    def __init__(self) -> None:
        self.calls: list[Call] = []
        self.meta: dict[str, Any] | None = None
        self.closed = False

    def start(self, meta: dict[str, Any]) -> None:
        self.meta = meta

    def event(self, t: float, record: Record) -> None:
        self.calls.append(("event", (t, record)))

    def can(self, frame: CanFrame) -> None:
        self.calls.append(("can", (frame,)))

    def frame(self, frame: Frame) -> None:
        # The task states are the run's live table (the other fields are fresh copies): kept as they are now.
        self.calls.append(("frame", (replace(frame, task_states=dict(frame.task_states)),)))

    def human(self, t: float, outputs: dict[str, float]) -> None:
        self.calls.append(("human", (t, outputs)))

    def kpi(self, t: float, values: dict[str, Any]) -> None:
        self.calls.append(("kpi", (t, values)))

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        self.calls.append(("metadata", (name, data)))

    def close(self) -> None:
        self.closed = True

    def mark(self) -> tuple[Call, ...]:
        """The calls so far (records are never changed after they are written: kept by reference)."""
        return tuple(self.calls)

    def rewind(self, mark: tuple[Call, ...]) -> None:
        """Back to ``mark``: a run restored in place to where the mark was taken records on from there."""
        del self.calls[len(mark):]

    def events(self) -> list[tuple[float, Record]]:
        return [args for name, args in self.calls if name == "event"]  # type: ignore[misc]


def replay(calls, recorder) -> None:
    """Hand ``calls`` (a :meth:`MemorySink.mark`) to ``recorder``'s sinks in their order."""
    for name, args in calls:
        getattr(recorder, name)(*args)
