"""``twin plan`` with a front-producing planner: table, PNG, JSON files, picking, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from planner import plan_file
from planner.mohgwo.model import build
from twin.cli import main
from twin.core.scenario import load


def test_plan_writes_front_png_json_and_plan(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    rc = main(["plan", "--scenario", "control_box", "--planner", "mohgwo-v1", "--seed", "1", "--pick", "2",
               "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "Pareto front" in text and "chosen K = 2 (index)" in text
    png = (out / "front.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    front = json.loads((out / "front.json").read_text())
    plan = json.loads((out / "plan.json").read_text())
    assert front["chosen"] == 2 and plan["pick"] == {"rule": "index", "index": 2, "weights": None}
    assert plan["scenario"] == "control_box" and plan["planner"] == "mohgwo-v1" and plan["seed"] == 1
    assert plan["budget"]["evaluations"] == plan["budget"]["population"] * (plan["budget"]["iterations"] + 1)
    assert plan["sequence"] == front["members"][2]["sequence"]
    # The stored objectives are the model's for that sequence.
    product = load("control_box").product
    model = build(product, selective=True)
    seq = [(model.ids.index(s["task"]), s["worker"]) for s in plan["sequence"]]
    f1, f2, f3 = model.objectives(seq)
    # The front stores objectives rounded to 9 decimals (planner/mohgwo/front.py).
    assert tuple(round(x, 9) for x in (f1, f2, f3)) == (plan["objectives"]["profit"], plan["objectives"]["cost"],
                                                          plan["objectives"]["time"])
    assert plan_file.read(out / "plan.json", product).tasks == tuple(s["task"] for s in plan["sequence"])


def test_plan_json_keeps_evaluator_keys_and_prefer(capsys) -> None:
    rc = main(["plan", "-s", "control_box", "-p", "mohgwo-v1", "--prefer", "profit=1", "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("scenario", "planner", "seed", "makespan_s", "safety_index", "assignments", "rounds", "violations"):
        assert key in doc
    assert doc["pick"]["rule"] == "prefer"
    best = max(m["objectives"]["profit"] for m in doc["front"])
    assert doc["front"][doc["chosen"]]["objectives"]["profit"] == best
    assert doc["finished"] and doc["violations"] == []
    assert [a["task"] for a in doc["assignments"]] == [s["task"] for s in doc["front"][doc["chosen"]]["sequence"]]


def _run(*args: str) -> subprocess.CompletedProcess:
    twin = Path(sys.executable).with_name("twin")  # the installed console script, as a user runs it
    return subprocess.run([str(twin), *args], capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)


def test_pick_out_of_range_is_one_line_exit_2() -> None:
    res = _run("plan", "--scenario", "control_box", "--planner", "mohgwo-v1", "--pick", "999")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--pick: 999 is out of range" in lines[0]
    assert "Traceback" not in res.stderr


def test_bad_prefer_and_front_options_on_plain_planner(capsys) -> None:
    assert main(["plan", "-s", "control_box", "-p", "mohgwo-v1", "--prefer", "speed=2"]) == 2
    assert "unknown objective 'speed'" in capsys.readouterr().err
    assert main(["plan", "-s", "hdd", "-p", "greedy-v1", "--pick", "0"]) == 2
    assert "does not produce a Pareto front" in capsys.readouterr().err
    # Without the new options a plain planner behaves as before.
    assert main(["plan", "-s", "hdd", "-p", "greedy-v1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["planner"] == "greedy-v1"


def test_unknown_rating_level_names_file_task_field(tmp_path, capsys) -> None:
    text = (load("control_box").path).read_text().replace('grasp = "low", tool = "common"',
                                                          'grasp = "slippery", tool = "common"', 1)
    bad = tmp_path / "box.toml"
    bad.write_text(text)
    assert main(["plan", "-s", str(bad), "-p", "mohgwo-v1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "box.toml: 1.complexity.grasp: unknown level 'slippery'" in err[0]


def test_interactive_pick_when_a_terminal_is_attached(tmp_path, monkeypatch, capsys) -> None:
    answers = iter(["x", "99", "1"])
    monkeypatch.setattr("sys.stdin.isatty", lambda: True, raising=False)
    monkeypatch.setattr("builtins.input", lambda prompt="": next(answers))
    assert main(["plan", "-s", "control_box", "-p", "mohgwo-v1", "--out", str(tmp_path)]) == 0
    assert "chosen K = 1 (interactive)" in capsys.readouterr().out
    assert json.loads((tmp_path / "plan.json").read_text())["pick"]["rule"] == "interactive"


PAPER_PLAN_002 = "1R-2H-4R-10H-12H-13H"  # 002 Sec. IV (step 4 read as task 10, see control_box.toml)


def test_default_pick_is_the_papers_plan_and_pick_by_content_is_stable(capsys) -> None:
    """002 Sec. IV: the expert's trade-off picks the paper's plan; a plan named by content is the
    same plan at every seed while its index on the front changes."""
    indices = set()
    for seed in (0, 1, 2):
        assert main(["plan", "-s", "control_box", "-p", "mohgwo-v1", "--seed", str(seed), "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        chosen = doc["front"][doc["chosen"]]
        label = "-".join(s["task"] + s["worker"][0].upper() for s in chosen["sequence"])
        assert doc["pick"]["rule"] == "expert" and label == PAPER_PLAN_002
        assert main(["plan", "-s", "control_box", "-p", "mohgwo-v1", "--seed", str(seed), "--json",
                     "--pick", PAPER_PLAN_002.lower().replace("-", ",")]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["pick"]["rule"] == "plan"
        assert [f"{a['task']}{a['worker'][0].upper()}" for a in doc["assignments"]] == PAPER_PLAN_002.split("-")
        indices.add(doc["chosen"])
    res = _run("plan", "-s", "control_box", "-p", "mohgwo-v1", "--pick", "1R-2H-9H")
    assert res.returncode == 2 and "not on this front" in res.stderr and "Traceback" not in res.stderr
