"""The CLI as a user meets it: JSON keys, exit codes, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def twin(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_plan_hdd_greedy_json() -> None:
    r = twin("plan", "--scenario", "hdd", "--planner", "greedy-v1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("scenario", "planner", "seed", "makespan_s", "safety_index", "assignments", "rounds", "violations"):
        assert key in out
    assert len(out["assignments"]) == 14 and out["violations"] == []
    assert {a["worker"] for a in out["assignments"] if a["task"] == "2"} == {"robot"}
    assert set(out["assignments"][0]) == {"task", "worker", "start_s", "end_s", "outcome"}
    assert set(out["rounds"][0]) >= {"round", "t_s", "decision", "preview", "cost", "latency_ms"}


def test_validate_cycle_one_line_exit_2(tmp_path: Path) -> None:
    text = (ROOT / "twin/scenarios/toybox.toml").read_text()
    edited = text.replace('robot_time = 6.0\nmodule = "lid"', 'robot_time = 6.0\nafter = ["4"]\nmodule = "lid"', 1)
    assert edited != text
    text = edited
    bad = tmp_path / "cyclic.toml"
    bad.write_text(text)
    r = twin("validate", str(bad))
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "precedence cycle" in lines[0] and str(bad) in lines[0]
    assert "Traceback" not in r.stderr


def test_validate_shipped_ok() -> None:
    files = sorted(str(p) for p in (ROOT / "twin/scenarios").glob("*.toml"))
    r = twin("validate", *files)
    assert r.returncode == 0, r.stderr


def test_unknown_planner_and_scenario_exit_2() -> None:
    for args in (("plan", "--scenario", "hdd", "--planner", "nope-v9"), ("plan", "--scenario", "nowhere")):
        r = twin(*args)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_scenarios_json_lists_shipped() -> None:
    r = twin("scenarios", "--json")
    assert r.returncode == 0
    names = {row["name"]: row["tasks"] for row in json.loads(r.stdout)}
    assert names["hdd"] == 14 and names["toybox"] == 7
