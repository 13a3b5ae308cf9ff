"""``twin train-predictor``: bad input exits 2 with one line; a small run writes weights and report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from planner.predictor import make_predictor

TWIN = [str(Path(sys.executable).with_name("twin"))]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*TWIN, *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args, needle", [
    (("--samples", "10"), "--samples: must be >= 200"),
    (("--epochs", "0"), "--epochs: must be >= 1"),
    (("--out", "w.txt"), "expected a .pt file"),
    (("--fmu", "/nonexistent.fmu"), "human-motion FMU not found"),
])
def test_bad_input_is_one_line_exit_2(args, needle) -> None:
    r = _run("train-predictor", *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_plan_with_unknown_predictor_exits_2() -> None:
    r = _run("plan", "-s", "hdd", "-p", "rhc-v1", "--predictor", "psychic")
    assert r.returncode == 2
    assert "known: none, rule-v1, cnn-v1" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.usefixtures("built_fmu")
def test_small_training_run_writes_weights_and_report(tmp_path: Path) -> None:
    out = tmp_path / "w.pt"
    r = _run("train-predictor", "--samples", "300", "--epochs", "1", "--seed", "4", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "w.json").read_text())
    assert rep["split"] == {"train": 210, "val": 45, "test": 45}
    assert rep["command"] == f"twin train-predictor --samples 300 --seed 4 --epochs 1 --out {out}"
    assert sum(map(sum, rep["confusion_matrix"])) == 45
    assert 0.0 <= rep["rule_v1_test_accuracy"] <= 1.0
    assert (tmp_path / "w_confusion.png").stat().st_size > 1000
    assert "cnn-v1 training report" in (tmp_path / "w.md").read_text()
    pred = make_predictor("cnn-v1", config={"weights": str(out)})
    assert pred.meta["samples"] == 300


@pytest.mark.usefixtures("built_fmu")
def test_predictors_are_scored_on_the_twins_own_stand_by_moves() -> None:
    """The in-twin check sees every stand-by move of the run, and both predictors judge the same moves."""
    from twin.perf.rhc import twin_rounds

    res = twin_rounds(seeds=1, planners=("greedy-v1",), scenarios=("toybox",))
    assert res["runs"] == 1
    # toybox: the human does some of its 7 tasks, each ends in one stand-by move.
    assert 1 <= res["stand_by_moves"] <= 7
    for k in ("rule_v1_accuracy", "cnn_v1_accuracy", "comfort_rule_share"):
        assert 0.0 <= res[k] <= 1.0
    assert res["rule_v1_accuracy"] * res["stand_by_moves"] == pytest.approx(round(res["rule_v1_accuracy"] *
                                                                                   res["stand_by_moves"]))
