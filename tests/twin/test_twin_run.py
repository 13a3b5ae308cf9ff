"""End-to-end co-simulation: MuJoCo cell + human FMU + CAN screwdriver, checked from the logs alone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner.rules import may_do
from twin.core.metrics import deterministic_view
from twin.core.orchestrator import Twin, TwinConfig
from twin.core.scenario import load

sys.path.insert(0, str(Path(__file__).parent))
from mcap_log import events, messages, metadata  # noqa: E402

RERUN = Path(sys.executable).parent / "rerun"
ROOT = Path(__file__).resolve().parents[2]


def _run(scenario: str, out: Path | None, seed: int = 0, planner: str = "greedy-v1", **kw) -> dict:
    sc = load(scenario)
    return Twin(sc, TwinConfig(planner=planner, seed=seed, **kw), out_dir=out, run_id=f"{scenario}-test").run()


@pytest.fixture(scope="module")
def toybox_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("toybox")
    return out, _run("toybox", out)


@pytest.fixture(scope="module")
def hdd_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("hdd")
    return out, _run("hdd", out, rerun=False)


def _check_invariants_from_mcap(path: Path, scenario: str) -> None:
    product = load(scenario).product
    evs = events(path)
    started = {}
    finished: dict[str, float] = {}
    for e in evs:
        if e["kind"] == "task_started":
            task = product.task(e["task"])
            # Never a hazardous task to the human; never a rusted screw to the cobot.
            assert may_do(e["worker"], task, product.cell), e
            for p in task.after:  # precedence (000 Eq. 7)
                assert p in finished and finished[p] <= e["t_s"] + 1e-9, (e, p)
            started[e["task"]] = e
        elif e["kind"] == "task_finished":
            finished[e["task"]] = e["t_s"]
        elif e["kind"] == "violation":
            pytest.fail(f"violation in the log: {e}")
    assert set(finished) == set(product.ids), "every task done"
    assert evs[-1]["kind"] == "run_finished" and not evs[-1]["interrupted"]


def test_toybox_end_to_end(toybox_run) -> None:
    out, summary = toybox_run
    assert summary["finished"] and summary["tasks_done"] == 7
    assert summary["unsafe_assignments"] == 0 and summary["violations"] == []
    _check_invariants_from_mcap(out / "run.mcap", "toybox")
    # Screw 7 is unsafe: done by the robot, over CAN.
    assert [a["worker"] for a in summary["assignments"] if a["task"] == "7"] == ["robot"]
    can = [json.loads(d) for _, _, d in messages(out / "run.mcap", ["/can"])]
    assert any(f["name"] == "SD_Command" and f["direction"] == "tx" for f in can)
    assert (out / "can.log").stat().st_size > 0


def test_hdd_end_to_end(hdd_run) -> None:
    out, summary = hdd_run
    assert summary["finished"] and summary["tasks_done"] == 14
    _check_invariants_from_mcap(out / "run.mcap", "hdd")
    assert [a["worker"] for a in summary["assignments"] if a["task"] == "2"] == ["robot"]


def test_summary_keys(toybox_run) -> None:
    _, s = toybox_run
    for key in ("scenario", "planner", "seed", "makespan_s", "safety_index", "assignments", "rounds", "violations",
                "min_separation_m", "protective_stops", "time_in_stop_s", "unsafe_assignments", "idle_time_s",
                "hand_path_length_m", "prediction_error_m", "planner_latency_ms", "rtf", "interrupted"):
        assert key in s
    assert s["interrupted"] is False and s["rtf"] > 0
    assert set(s["assignments"][0]) >= {"task", "worker", "start_s", "end_s", "outcome"}


def test_independent_readers_accept_files(toybox_run) -> None:
    out, _ = toybox_run
    env = {**os.environ, "XDG_CONFIG_HOME": str(out / "xdg")}
    r = subprocess.run([str(RERUN), "mcap", "check", str(out / "run.mcap")], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([str(RERUN), "rrd", "verify", str(out / "run.rrd")], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    topics = {t for t, _, _ in messages(out / "run.mcap")}
    assert {"/tf", "/scene", "/log", "/planner/decision", "/kpi", "/can", "/human", "/events"} <= topics
    # Every event is a line of the viewer's text log too (sent in columns, not one log call per line).
    r = subprocess.run([str(RERUN), "rrd", "print", "-v", str(out / "run.rrd")], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("Chunk(")]
    rows = sum(int(ln.split(" with ")[1].split(" rows")[0]) for ln in lines
               if ln.split(" - ")[1] in ("/log/events", "/log/decisions"))
    assert rows == sum(1 for t, _, _ in messages(out / "run.mcap") if t == "/events") > 10
    meta = metadata(out / "run.mcap")
    assert json.loads(meta["scenario"]["toml"])["product"]["name"] == "toybox"
    assert json.loads(meta["config"]["planner"]) == "greedy-v1"


def test_same_seed_same_run(toybox_run, tmp_path) -> None:
    out, first = toybox_run
    second = _run("toybox", tmp_path)
    assert deterministic_view(second) == deterministic_view(first)
    a = messages(out / "run.mcap")
    b = messages(tmp_path / "run.mcap")
    assert len(a) == len(b)
    assert a == b


def test_interrupted_run_leaves_readable_logs(tmp_path) -> None:
    out = tmp_path / "run"
    # The lock-step master on the largest shipped product, paced at 20 simulated seconds per wall second (a live
    # server on free ports): still running when the signal comes, however fast this machine steps it.
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "run", "--scenario", "cover16", "--planner",
                             "greedy-v1", "--lockstep", "--out", str(out), "--quiet", "--live", "--port", "0",
                             "--rerun-port", "0", "--speed", "20"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 120
    # The run writes into a temporary sibling (.run.tmp-PID) and moves it into place when it ends.
    while not list(tmp_path.glob(".run.tmp-*/run.rrd")) and time.time() < deadline:  # both logs open
        time.sleep(0.2)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    evs = events(out / "run.mcap")
    assert evs[-1]["kind"] == "run_finished" and evs[-1]["interrupted"] is True
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "xdg")}
    r = subprocess.run([str(RERUN), "rrd", "verify", str(out / "run.rrd")], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_failures_come_from_the_components_and_are_replanned(tmp_path) -> None:
    """003 hidden truth in the twin: a failed removal returns to the pool, the planner re-plans, all gets done."""
    s = _run("product_a", tmp_path, seed=2, planner="fdsp-v1", rerun=False)
    failed = [a for a in s["assignments"] if a["outcome"] == "failed"]
    assert failed, "seed 2 draws at least one failed removal"
    assert s["finished"] and s["tasks_done"] == 9
    evs = events(tmp_path / "run.mcap")
    fails = [e for e in evs if e["kind"] == "task_failed"]
    assert len(fails) == len(failed)
    for f in fails:  # the failed task came back and was done later
        assert any(e["kind"] == "task_finished" and e["task"] == f["task"] and e["t_s"] > f["t_s"] for e in evs)
    screw_fail = [f for f in fails if load("product_a").product.task(f["task"]).kind == "screw"]
    for f in screw_fail:  # a screw fails on the screwdriver's torque limit, over CAN
        assert f["reason"] == "torque_limit", f


def test_run_a_picked_plan(tmp_path) -> None:
    """twin plan --pick writes a plan; twin run --plan executes it with fixed-plan-v1."""
    plan_dir = tmp_path / "plan"
    r = subprocess.run([sys.executable, "-m", "twin.cli", "plan", "--scenario", "control_box", "--planner",
                        "mohgwo-v1", "--pick", "0", "--out", str(plan_dir)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    plan = json.loads((plan_dir / "plan.json").read_text())
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "twin.cli", "run", "--scenario", "control_box", "--plan",
                        str(plan_dir / "plan.json"), "--out", str(out), "--quiet", "--no-rerun"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["planner"] == "fixed-plan-v1" and s["finished"]
    planned = [(step["task"], step["worker"]) for step in plan["sequence"]]
    done = [(a["task"], a["worker"]) for a in s["assignments"] if a["outcome"] == "done"]
    assert sorted(done) == sorted(planned)


RUSTY = """
[product]
name = "rusty"
[cell]
mode = "parallel"
cobot_may_remove_rusted = true     # let the cobot try: the screwdriver decides
human_start = [0.62, 0.08, 0.10]
[[task]]
id = "a"
name = "rusted screw"
kind = "screw"
position = [0.0, 0.0, 0.02]
condition = "rusted"
human_time = 8.0
robot_time = 2.0
[[task]]
id = "b"
name = "normal screw"
kind = "screw"
position = [-0.1, -0.15, 0.02]
human_time = 6.0
robot_time = 2.0
"""


def test_rusted_screw_fails_on_torque_then_goes_to_the_human(tmp_path) -> None:
    """001 Sec. 3.1.1 in the twin: the cobot's screwdriver stops at its torque limit; the planner re-plans."""
    path = tmp_path / "rusty.toml"
    path.write_text(RUSTY)
    out = tmp_path / "run"
    s = Twin(load(path), TwinConfig(seed=0, rerun=False), out_dir=out).run()
    attempts = [(a["task"], a["worker"], a["outcome"], a.get("reason")) for a in s["assignments"]]
    assert ("a", "robot", "failed", "torque_limit") in attempts
    assert ("a", "human", "done", None) in attempts and s["finished"]
    can = [json.loads(d) for _, _, d in messages(out / "run.mcap", ["/can"])]
    faults = [f for f in can if f["name"] == "SD_Status" and f["signals"].get("Fault") not in (None, 0, "none")]
    assert faults, "the torque-limit fault travelled over CAN"
