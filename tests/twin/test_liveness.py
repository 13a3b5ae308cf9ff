"""A twin that cannot hang silently: the stall regression, the watchdog's ladder, blocked tasks, exit 3,
and the rule book judged the same way by the evaluator and the twin."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from planner import registry
from planner.evaluator import run_planner
from twin.core.components.liveness import ProgressWatchdog, StallLadder, aside_point, distance_to_segment
from twin.core.orchestrator import Twin, TwinConfig
from twin.core.scenario import load

sys.path.insert(0, str(Path(__file__).parent))
from mcap_log import events  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
TWIN = Path(sys.executable).with_name("twin")


def _twin(scenario, planner: str, out: Path | None = None, **kw) -> dict:
    sc = load(scenario) if isinstance(scenario, (str, Path)) else scenario
    cfg = TwinConfig(planner=planner, logging=out is not None, rerun=False, **kw)
    return Twin(sc, cfg, out_dir=out, run_id="liveness-test").run()


# -- the watchdog and the step-aside geometry, on their own ------------------------------------------------------------

def test_watchdog_reports_a_stall_only_after_the_timeout_without_progress() -> None:
    w = ProgressWatchdog(timeout_s=30.0)
    hand, tool = (0.8, 0.0, 0.1), (0.4, 0.0, 0.2)
    assert not w.step(0.0, hand, tool, task_event=False)
    assert not w.step(29.9, (0.805, 0.0, 0.1), tool, task_event=False)   # 5 mm: not a move
    assert w.step(30.0, hand, tool, task_event=False)
    w.reset(30.0, hand, tool)
    assert not w.step(59.0, hand, tool, task_event=False)
    assert not w.step(59.5, (0.82, 0.0, 0.1), tool, task_event=False)    # 2 cm: progress
    assert not w.step(89.0, (0.82, 0.0, 0.1), tool, task_event=False)
    assert not w.step(89.4, (0.82, 0.0, 0.1), tool, task_event=True)     # a task ended
    assert w.step(119.4, (0.82, 0.0, 0.1), tool, task_event=False)
    with pytest.raises(ValueError):
        ProgressWatchdog(0.0)


def test_aside_point_clears_the_tools_whole_way_and_retries_elsewhere() -> None:
    tool, target = (0.48, -0.092, 0.1), (0.55, 0.05, 0.0)
    hand = (0.50, -0.05, 0.05)  # right beside the way
    clear = 0.35
    seen = []
    for attempt in range(4):
        p = aside_point(hand, tool, target, clear, attempt, fallback=(0.85, 0.0, 0.1))
        assert p is not None
        assert distance_to_segment(p, tool, target) >= clear - 1e-9
        assert math.dist(p[:2], tool[:2]) >= clear - 1e-9
        seen.append(p)
    assert len({tuple(round(c, 6) for c in p) for p in seen}) >= 2  # a retry goes another way
    assert aside_point(hand, tool, target, 5.0, 0) is None            # nothing that far inside the workspace


def test_stall_ladder_steps_aside_then_replans_then_gives_up() -> None:
    lad = StallLadder(max_asides=2, max_replans=1)
    assert [lad.next_action(True, True) for _ in range(4)] == ["aside", "aside", "replan", "deadlock"]
    lad.clear()
    assert lad.next_action(False, False) == "deadlock"


# -- the stall regression ------------------------------------------------------------------------------------------------

def test_operator_step_aside_inside_the_stop_distance_no_longer_stalls(tmp_path) -> None:
    """tests/twin/data/stall_aside.toml stalled greedy-v1 at 41.3 s (see the file's header); now it finishes and
    every step-aside point lies clear of the tool by the stop distance in force."""
    s = _twin(DATA / "stall_aside.toml", "greedy-v1", tmp_path, max_sim_time=300.0)
    assert s["finished"] and s["end_reason"] == "finished" and s["tasks_done"] == 8, s["end_reason"]
    assert s["makespan_s"] < 150.0
    asides = [e for e in events(tmp_path / "run.mcap") if e["kind"] == "message" and "steps aside" in e["text_"]]
    assert asides
    for e in asides:
        m = re.search(r"to \(([-\d.]+), ([-\d.]+)\).*tool at \(([-\d.]+), ([-\d.]+)\), clearance ([\d.]+)", e["text_"])
        assert m, e["text_"]
        ax, ay, tx, ty, clear = (float(g) for g in m.groups())
        assert math.dist((ax, ay), (tx, ty)) >= min(clear, 0.17 + 0.03), e["text_"]  # outside stop distance + margin


# -- blocked and deadlock --------------------------------------------------------------------------------------------------

def _seized_toybox(tmp_path: Path) -> Path:
    """Toybox whose hazardous screw 7 is rusted and the cobot allowed to try it: the CAN screwdriver hits its
    torque limit on every attempt and nobody else may do it."""
    text = (ROOT / "twin/scenarios/toybox.toml").read_text()
    text = text.replace('[cell]\n', '[cell]\ncobot_may_remove_rusted = true\n', 1)
    text = text.replace("hazardous = true", 'condition = "rusted"\nhazardous = true', 1)
    path = tmp_path / "toybox_seized.toml"
    path.write_text(text)
    return path


def test_repeated_failures_block_the_task_and_the_cli_exits_3(tmp_path) -> None:
    scenario = _seized_toybox(tmp_path)
    out = tmp_path / "run"
    r = subprocess.run([str(TWIN), "run", "--scenario", str(scenario), "--planner", "greedy-v1", "--mode", "parallel",
                        "--out", str(out), "--quiet", "--no-rerun"], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    assert r.returncode == 3, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("twin: ") and "blocked" in lines[0], r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert not s["finished"] and s["end_reason"] == "blocked" and s["blocked"] == ["7"]
    assert s["tasks_failed"] == 3 and s["tasks_done"] == 6  # capped at 3 attempts, the rest goes on
    assert s["sim_time_s"] < 300  # not max_sim_time
    evs = events(out / "run.mcap")
    blocked = [e for e in evs if e["kind"] == "task_blocked"]
    assert len(blocked) == 1 and blocked[0]["task"] == "7" and blocked[0]["worker"] is None


class _Idle:
    """Never assigns anything: the cell can only stall."""

    id = "idle-test"

    def reset(self, product, config=None) -> None:
        self.product = product

    def decide(self, state):
        from planner.domain import Decision

        return Decision((), note="nothing")

    def observe(self, event) -> None:
        return None


def test_a_planner_that_assigns_nothing_ends_as_deadlock_not_max_sim_time(monkeypatch) -> None:
    monkeypatch.setitem(registry.BUILTIN, "idle-test", f"{__name__}:_Idle")
    s = _twin("toybox", "idle-test", watchdog_s=5.0, max_sim_time=600.0)
    assert not s["finished"] and s["end_reason"] == "deadlock"
    assert s["sim_time_s"] <= 5.0 * 3 + 1  # a re-plan, then the end -- never the 600 s limit
    assert s["deadlock"]["blocker"] == "planner idle-test" and "no admissible assignment" in s["deadlock"]["reason"]


# -- the same rules in both engines ----------------------------------------------------------------------------------------

class _Mischief:
    """greedy-v1, except that its first decision also asks for four things the rule book refuses."""

    id = "mischief-test"

    def reset(self, product, config=None) -> None:
        from planner.baselines import GreedyPlanner

        self.inner = GreedyPlanner()
        self.inner.reset(product, config)
        self.rounds = 0

    def decide(self, state):
        from planner import rules
        from planner.domain import Assignment, Decision

        self.rounds += 1
        d = self.inner.decide(state)
        if self.rounds > 1:
            return d
        bad = [Assignment("7", "human"),   # hazardous to the human (000 Eq. 6)
               Assignment("4", "robot")]   # before 1-3 (000 Eq. 7)
        other = "robot" if d.assignments[0].worker == "human" else "human"
        spare = [t for t in rules.startable(self.inner.product, state, other) if t.id != d.assignments[0].task]
        extra = [Assignment(spare[0].id, other)]  # a second worker in a sequential cell (000 Sec. II-3)
        return Decision(tuple(bad) + d.assignments + tuple(extra))

    def observe(self, event) -> None:
        self.inner.observe(event)


def _kinds(violations) -> Counter:
    return Counter((v["kind"], v["task"], v["worker"]) for v in violations if v["kind"] != "ssm")


def test_evaluator_and_twin_record_the_same_violations(monkeypatch) -> None:
    """A sequential cut, a hazardous task and a precedence breach: same kinds, tasks and counts in both engines."""
    monkeypatch.setitem(registry.BUILTIN, "mischief-test", f"{__name__}:_Mischief")
    sc = load("toybox")
    ev = run_planner(sc.product, "mischief-test", seed=0, record_latency=False).to_json()
    tw = _twin(sc, "mischief-test")
    assert ev["violation_counts"] == {k: n for k, n in tw["violation_counts"].items() if k != "ssm"}
    assert _kinds(ev["violations"]) == _kinds(tw["violations"])
    kinds = {k for k, _, _ in _kinds(ev["violations"])}
    assert {"hazardous_to_human", "precedence", "sequential"} <= kinds
    assert ev["finished"] and tw["finished"]


def test_fixed_plan_runs_compare_key_by_key() -> None:
    """The same fixed-plan-v1 plan through both engines: the same violation counts and the same done tasks."""
    from planner.fixed_plan import FixedPlanPlanner

    for name in ("toybox", "stackelberg_case2"):
        sc = load(name)
        plan = FixedPlanPlanner.conformance_config(sc.product, 0)["plan"]
        ev = run_planner(sc.product, "fixed-plan-v1", seed=0, config={"plan": plan}, record_latency=False).to_json()
        tw = _twin(sc, "fixed-plan-v1", planner_config={"plan": plan})
        for key in ("violation_counts", "finished", "end_reason"):
            mine = tw[key] if key != "violation_counts" else {k: n for k, n in tw[key].items() if k != "ssm"}
            assert ev[key] == mine, (name, key, ev[key], tw[key])
        assert sorted((a["task"], a["worker"]) for a in ev["assignments"]) == \
            sorted((a["task"], a["worker"]) for a in tw["assignments"])
