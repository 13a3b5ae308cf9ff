"""Reviewer notes: a sidecar ``review/notes.jsonl`` next to the run, never the log itself.

One JSON object a line: ``{"at": UTC ISO time, "by": who, "verdict":
"approve" | "reject" | null, "note": text}``. Appending is the only write, so
the history of a review is kept and the run's own files stay untouched.
"""

from __future__ import annotations

import datetime as dt
import getpass
import json
import os
from pathlib import Path
from typing import Any

NOTES_FILE = Path("review") / "notes.jsonl"
VERDICTS = ("approve", "reject")


def notes_path(run_dir: Path) -> Path:
    return Path(run_dir) / NOTES_FILE


def default_reviewer() -> str:
    user = os.environ.get("USER") or os.environ.get("LOGNAME")
    if user:
        return user
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "unknown"


def add_note(run_dir: Path, text: str, *, by: str | None = None, verdict: str | None = None,
             now: dt.datetime | None = None) -> dict[str, Any]:
    """Append one note; returns the record written."""
    if verdict not in (None, *VERDICTS):
        raise ValueError(f"verdict must be one of {VERDICTS}, got {verdict!r}")
    when = (now or dt.datetime.now(dt.UTC)).astimezone(dt.UTC).replace(microsecond=0)
    rec = {"at": when.isoformat().replace("+00:00", "Z"), "by": by or default_reviewer(), "verdict": verdict,
           "note": text}
    path = notes_path(run_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(rec, ensure_ascii=False) + "\n")
    return rec


def read_notes(run_dir: Path) -> list[dict[str, Any]]:
    """All notes of a run, oldest first; unreadable lines are skipped."""
    path = notes_path(run_dir)
    if not path.is_file():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict):
            out.append(rec)
    return out


def verdict(notes: list[dict[str, Any]]) -> str | None:
    """The latest approve/reject among the notes (a later verdict overrides an earlier one)."""
    for rec in reversed(notes):
        if rec.get("verdict") in VERDICTS:
            return rec["verdict"]
    return None
