"""Waiting for a live run's pending decision, for the tests that drive the live server with the project's client."""

from __future__ import annotations

import json
import time


def next_pending(client, seen: set[int], timeout: float = 60.0) -> dict | None:
    """The next ``/supervisor/pending`` decision of a round not seen yet that still waits for a verdict."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = client.next_message({"/supervisor/pending"}, timeout=1.0)
        if m is None:
            if client.closed:
                return None
            continue
        p = json.loads(m[2])
        if p["round"] not in seen and not all(a["decided"] for a in p["assignments"]):
            seen.add(p["round"])
            return p
    return None


def start_live(out, *extra: str, scenario: str = "toybox", planner: str = "greedy-v1"):
    """``twin run --live`` on free ports in a subprocess: (the process, its ws:// address)."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    cmd = [sys.executable, "-m", "twin.cli", "run", "-s", scenario, "-p", planner, "--out", str(out), "-q", "--live",
           "--port", "0", "--rerun-port", "0", *extra]
    proc = subprocess.Popen(cmd, cwd=Path(__file__).resolve().parents[2], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stderr:
        lines.append(line)
        m = re.search(r"ws://127\.0\.0\.1:\d+", line)
        if m:
            return proc, m.group(0)
    proc.wait(30)
    raise AssertionError(f"no live address; stderr: {''.join(lines)}")


def approve_rest(client, seen: set[int], timeout: float = 120.0) -> None:
    """Approve every decision still to come, until the run ends."""
    while (p := next_pending(client, seen, timeout=timeout)) is not None:
        client.call("/supervisor/approve", {"round": p["round"]})


def stop(proc) -> None:
    """Kill a live run a test left running (after a failure)."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()
