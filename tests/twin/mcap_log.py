"""Reading a run's MCAP back with the independent ``mcap`` reader (tests only)."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader


def messages(path: Path, topics: list[str] | None = None) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        r = make_reader(f)
        return [(c.topic, m.log_time, bytes(m.data)) for _, c, m in r.iter_messages(topics=topics, log_time_order=False)]


def events(path: Path) -> list[dict]:
    return [json.loads(d) for _, _, d in messages(path, ["/events"])]


def metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        r = make_reader(f)
        return {m.name: dict(m.metadata) for m in r.iter_metadata()}
