"""`twin evolve` as a user meets it: files written, state carried over, one-line errors."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


TWIN = Path(sys.executable).parent / "twin"


def twin(*args: str) -> subprocess.CompletedProcess:
    # The installed console script (as users run it), not `python -m twin.cli`.
    return subprocess.run([str(TWIN), *args], capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_evolve_writes_failures_plots_sequence_and_state(tmp_path: Path) -> None:
    out = tmp_path / "ev"
    state = tmp_path / "state.json"
    r = twin("evolve", "--scenario", "product_a", "--episodes", "6", "--seed", "2", "--out", str(out),
             "--state", str(state), "--track", "C1:y+", "--track", "F1:y+", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["episodes"] == 6
    for name in ("failures.csv", "episodes.json", "confidence.png", "failures.png", "recommended.json",
                 "steady_state.csv", "state.json", "report.md"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader((out / "failures.csv").open()))
    assert [int(x["episode"]) for x in rows] == list(range(1, 7))
    assert sum(int(x["failures"]) for x in rows) == summary["failures_total"]
    rec = json.loads((out / "recommended.json").read_text())
    assert {"mode", "most_feasible", "most_confident", "best_overall", "planned"} <= set(rec)
    assert sorted(t for t, _ in rec["planned"]["sequence"]) == sorted(["C1", "C2", "C3", "C4", "C5",
                                                                         "F1", "F2", "F3", "F4"])
    assert (out / "confidence.png").read_bytes()[:4] == b"\x89PNG"
    assert "Recommended sequences" in (out / "report.md").read_text()
    # The outer loop continues from the state file in a fresh process.
    assert json.loads(state.read_text())["run_size"] == 6
    r2 = twin("evolve", "--scenario", "product_a", "--episodes", "2", "--out", str(tmp_path / "ev2"),
              "--state", str(state))
    assert r2.returncode == 0, r2.stderr
    assert json.loads(state.read_text())["run_size"] == 8


def test_evolve_same_seed_same_output(tmp_path: Path) -> None:
    for k in ("a", "b"):
        assert twin("evolve", "--scenario", "product_b", "--episodes", "4", "--out", str(tmp_path / k)).returncode == 0
    assert (tmp_path / "a" / "failures.csv").read_text() == (tmp_path / "b" / "failures.csv").read_text()


@pytest.mark.parametrize("args, needle", [
    (["--episodes", "0"], "--episodes"),
    (["--cof", "F9=0.1,0.2"], "unknown task 'F9'"),
    (["--cof", "F1=0.5"], "TASK=LOW,HIGH"),
    (["--cof", "F1=0.4,0.2"], "0 <= LOW <= HIGH <= 1"),
    (["--track", "C1:z+"], "unknown direction"),
    (["--handover-rate", "2"], "--handover-rate"),
])
def test_evolve_bad_input_one_line_exit_2(tmp_path: Path, args: list[str], needle: str) -> None:
    r = twin("evolve", "--scenario", "product_a", "--episodes", "1", "--out", str(tmp_path), *args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_evolve_foreign_state_file_one_line(tmp_path: Path) -> None:
    state = tmp_path / "b.json"
    assert twin("evolve", "--scenario", "product_b", "--episodes", "1", "--out", str(tmp_path / "b"),
                "--state", str(state)).returncode == 0
    r = twin("evolve", "--scenario", "product_a", "--episodes", "1", "--out", str(tmp_path / "a"),
             "--state", str(state))
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(state) in lines[0] and "ids" in lines[0]
