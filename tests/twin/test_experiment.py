"""``twin experiment``: sweep files, bundles, resumability, local vs Ray backends, the twin engine."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from planner.evaluator import run_planner
from twin.cli import main
from twin.core.orchestrator import Twin, TwinConfig
from twin.core.scenario import load
from twin.experiment import deterministic_columns, load_sweep, run_sweep
from twin.experiment.episode import is_finished
from twin.perf.sweep import bench_sweep

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "sweeps" / "scenarios" / "screws3.toml"

EVAL_SWEEP = """
name = "small"
engine = "evaluator"
planners = ["greedy-v1", "random-v1"]
scenarios = ["toybox", "hdd"]
seeds = [0, 1]
"""


def _write(tmp: Path, text: str, name: str = "sweep.toml") -> Path:
    p = tmp / name
    p.write_text(textwrap.dedent(text))
    return p


def _mtimes(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.glob("*/summary.json")}


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    sweep = _write(tmp, EVAL_SWEEP)
    report = run_sweep(sweep, logs=tmp / "logs", backend="local", workers=2, progress=False)
    return tmp, sweep, report


# --- sweep files ---------------------------------------------------------------------------------

def test_bad_sweep_file_one_line_per_problem(tmp_path, capsys) -> None:
    bad = _write(tmp_path, """
        engine = "fast"
        planners = ["greedy-v1", "nope-v9", "fixed-plan-v1"]
        scenarios = ["toybox", "missing.toml"]
        seeds = [0, "1"]
        colour = "red"
        [grid]
        horizon = [0, 2]
        predictor = ["oracle"]
        speed = [1]
        """)
    assert main(["experiment", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith(f"twin: {bad}: ") for line in err), err
    err = [line.removeprefix("twin: ") for line in err]
    fields = [line.split(": ")[1] for line in err]
    for fld in ("colour", "name", "engine", "planners[1]", "planners[2]", "seeds", "scenarios[1]",
                "grid.horizon[0]", "grid.predictor[0]", "grid.speed"):
        assert fld in fields, (fld, err)
    assert "Traceback" not in "\n".join(err)
    assert not (tmp_path / "logs").exists()


def test_scenario_problems_pass_through(tmp_path, capsys) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text(TINY.read_text().replace('kind = "screw"', 'kind = "bolt"', 1))
    sweep = _write(tmp_path, f"""
        name = "x"
        planners = ["greedy-v1"]
        scenarios = ["{broken.name}"]
        seeds = [0]
        mcap = false
        rerun = true
        """)
    assert main(["experiment", str(sweep)]) == 2
    err = capsys.readouterr().err
    assert f"{broken}: 1.kind: expected one of screw, part" in err
    assert f"{sweep}: rerun: needs mcap = true" in err


@pytest.mark.parametrize("path", sorted((ROOT / "sweeps").glob("*.toml")), ids=lambda p: p.name)
def test_example_sweeps_validate(path: Path) -> None:
    sweep = load_sweep(path)
    eps = sweep.episodes(Path("logs"))
    assert len(eps) == len({e.id for e in eps}) == (len(sweep.planners) * len(sweep.scenarios) * len(sweep.seeds)
                                                    * max(1, _grid_size(sweep)))


def _grid_size(sweep) -> int:
    n = 1
    for values in sweep.grid.values():
        n *= len(values)
    return n


def test_grid_expansion_order_and_ids(tmp_path) -> None:
    sweep = load_sweep(_write(tmp_path, """
        name = "g"
        engine = "evaluator"
        planners = ["rhc-v1"]
        scenarios = ["toybox"]
        seeds = [3]
        [grid]
        predictor = ["none", "rule-v1"]
        horizon = [2, 3]
        """))
    eps = sweep.episodes(tmp_path / "logs")
    # Grid axes nest in a fixed order (horizon, predictor, mode), whatever the file's order.
    assert [e.id for e in eps] == ["toybox_rhc-v1_s3_horizon=2_predictor=none",
                                   "toybox_rhc-v1_s3_horizon=2_predictor=rule-v1",
                                   "toybox_rhc-v1_s3_horizon=3_predictor=none",
                                   "toybox_rhc-v1_s3_horizon=3_predictor=rule-v1"]
    assert all(Path(e.out_dir).parent == (tmp_path / "logs" / "g").resolve() for e in eps)


# --- local backend: bundles, table, plots, resume -------------------------------------------------------

def test_local_sweep_writes_bundles_table_and_plots(local_run) -> None:
    tmp, _, report = local_run
    folder = tmp / "logs" / "small"
    assert len(report.ran) == 8 and not report.skipped and not report.errors
    df = report.table
    assert list(df["planner"].unique()) == ["greedy-v1", "random-v1"]
    assert len(df) == 8 and df["finished"].all()
    csv = pd.read_csv(folder / "results.csv")
    parquet = pd.read_parquet(folder / "results.parquet")
    assert list(csv["episode"]) == list(parquet["episode"]) == list(df["episode"])
    assert parquet["makespan_s"].tolist() == df["makespan_s"].tolist()
    # The end reason of every episode, and their counts per planner.
    assert set(csv["end_reason"]) == {"finished"}
    reasons = pd.read_csv(folder / "end_reasons.csv")
    assert reasons.to_dict("records") == [{"planner": "greedy-v1", "end_reason": "finished", "episodes": 4},
                                          {"planner": "random-v1", "end_reason": "finished", "episodes": 4}]
    for _, row in df.iterrows():  # every number is the evaluator's, episode by episode
        res = run_planner(load(row["scenario"]).product, row["planner"], seed=int(row["seed"]),
                          config={"predictor": "none"})
        assert row["makespan_s"] == res.makespan_s and row["safety_index"] == res.safety_index
        s = json.loads((folder / row["episode"] / "summary.json").read_text())
        assert s["episode"]["planner"] == row["planner"] and s["assignments"] == res.assignments
    # Seeds matter for random-v1 (else the sweep would not be sweeping anything).
    rnd = df[(df["planner"] == "random-v1") & (df["scenario"] == "hdd")]
    assert rnd["makespan_s"].nunique() == 2
    for name in ("greedy-v1.png", "random-v1.png", "kpis.png"):
        png = folder / "plots" / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_second_run_resumes_without_rerunning(local_run, capsys) -> None:
    tmp, sweep, first = local_run
    folder = tmp / "logs" / "small"
    before = _mtimes(folder)
    assert len(before) == 8
    assert main(["experiment", str(sweep), "--logs", str(tmp / "logs"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "ran 0, skipped 8" in out
    assert _mtimes(folder) == before  # not one episode re-ran
    again = pd.read_parquet(folder / "results.parquet")
    cols = deterministic_columns(first.table)
    pd.testing.assert_frame_equal(again[cols], first.table[cols])


def test_incomplete_summary_is_rerun(local_run) -> None:
    tmp, sweep, first = local_run
    folder = tmp / "logs" / "small"
    victim = folder / "hdd_random-v1_s1" / "summary.json"
    victim.write_text(victim.read_text()[:200])  # a half-written file
    stale = folder / "toybox_greedy-v1_s0" / "summary.json"
    s = json.loads(stale.read_text())
    s["episode"]["seed"] = 99  # a summary of some other grid point
    stale.write_text(json.dumps(s))
    before = _mtimes(folder)
    report = run_sweep(sweep, logs=tmp / "logs", workers=2, progress=False)
    assert sorted(report.ran) == ["hdd_random-v1_s1", "toybox_greedy-v1_s0"] and len(report.skipped) == 6
    after = _mtimes(folder)
    assert sorted(k for k in after if after[k] != before[k]) == ["hdd_random-v1_s1/summary.json",
                                                                  "toybox_greedy-v1_s0/summary.json"]
    cols = deterministic_columns(first.table)
    pd.testing.assert_frame_equal(report.table[cols], first.table[cols])
    assert all(is_finished(ep) for ep in report.episodes)


# --- Ray backend -------------------------------------------------------------------------------------------

@pytest.mark.ray
def test_ray_backend_gives_the_same_table(local_run, tmp_path) -> None:
    pytest.importorskip("ray", reason="optional extra: pip install 'hrc-twin[ray]'")
    _, sweep, local = local_run
    report = run_sweep(sweep, logs=tmp_path / "logs", backend="ray", workers=2, progress=False)
    assert len(report.ran) == 8 and not report.errors
    cols = deterministic_columns(local.table)
    assert "wall_s" not in cols and "makespan_s" in cols
    pd.testing.assert_frame_equal(report.table[cols], local.table[cols])
    a = pd.read_parquet(tmp_path / "logs" / "small" / "results.parquet")
    pd.testing.assert_frame_equal(a[cols], local.table[cols])


def test_ray_missing_is_one_actionable_line(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError, as where it is not installed
    sweep = _write(tmp_path, EVAL_SWEEP)
    assert main(["experiment", str(sweep), "--backend", "ray", "--logs", str(tmp_path / "logs")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'hrc-twin[ray]'" in err[0], err
    assert not (tmp_path / "logs").exists()


def test_bad_options(tmp_path, capsys) -> None:
    sweep = _write(tmp_path, EVAL_SWEEP)
    assert main(["experiment", str(sweep), "--backend", "spark"]) == 2
    assert main(["experiment", str(sweep), "--workers", "0"]) == 2
    assert main(["experiment", str(sweep), "--address", "x:1"]) == 2
    err = capsys.readouterr().err
    assert "--backend" in err and "--workers" in err and "--address" in err


# --- the twin engine -----------------------------------------------------------------------------------------

def test_twin_engine_sweep(tmp_path) -> None:
    """Co-simulated episodes (MuJoCo, FMU, CAN) with MCAP bundles, equal to a direct twin run."""
    sweep = _write(tmp_path, f"""
        name = "cosim"
        engine = "twin"
        planners = ["greedy-v1", "random-v1"]
        scenarios = ["{TINY}"]
        seeds = [0]
        mcap = true
        """)
    two = run_sweep(sweep, logs=tmp_path / "a", workers=2, progress=False)
    assert len(two.ran) == 2 and not two.errors
    for _, row in two.table.iterrows():
        assert row["finished"] and row["tasks_done"] == 3 and row["can_frames"] > 0 and row["rtf"] > 0
        run = tmp_path / "a" / "cosim" / row["episode"]
        assert (run / "run.mcap").stat().st_size > 0 and (run / "can.log").stat().st_size > 0
        assert not (run / "run.rrd").exists()  # rerun = false
        s = json.loads((run / "summary.json").read_text())
        assert s["engine"] == "twin" and s["can_stats"]["tx"] > 0
    # A co-simulated episode is the same run `twin run` makes (same seeds, same KPIs).
    direct = Twin(load(str(TINY)), TwinConfig(planner="greedy-v1", seed=0, logging=False)).run()
    row = two.table.set_index("planner").loc["greedy-v1"]
    assert row["makespan_s"] == direct["makespan_s"] and row["safety_index"] == direct["safety_index"]
    # The bundles are what `twin compare` reads.
    from twin.review.compare import find_runs

    assert len(find_runs([tmp_path / "a" / "cosim"])) == 2


def test_bench_sweep_figures() -> None:
    res = bench_sweep(planners=("greedy-v1",), seeds=3, engine="evaluator")
    assert res["episodes_1"] == res["episodes_2"] == 3
    assert res["episodes_per_min_1"] > 0 and res["episodes_per_min_2"] > 0
    assert res["speedup_2_over_1"] == pytest.approx(res["episodes_per_min_2"] / res["episodes_per_min_1"])
