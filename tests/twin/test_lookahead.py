"""lookahead-v1: the base planner's top-k decisions rolled forward in forks of the twin."""

from __future__ import annotations

import json

import pytest
from cli_lines import one_line

from planner.check import check_planner
from planner.domain import Assignment
from planner.registry import available_planners, load_class
from twin.apps.generate import generate_product
from twin.cli import main
from twin.core.config import resolve
from twin.core.orchestrator import Twin

FAST = {"k": 2, "horizon_s": 8.0}


def _run(scenario, params, tmp_path=None, name="a"):
    sc, cfg = resolve(scenario, planner="lookahead-v1", params=params, logging=False, rerun=False)
    return Twin(sc, cfg, run_id=name).run()


def test_registered_through_the_entry_point_with_declared_keys(capsys):
    assert "lookahead-v1" in available_planners()
    assert "lookahead-v1" not in available_planners(evaluator=True)
    assert main(["planners", "--json"]) == 0
    rows = {r["id"]: r for r in json.loads(capsys.readouterr().out)}
    keys = {k["name"] for k in rows["lookahead-v1"]["keys"]}
    assert {"base", "k", "horizon_s", "stop_penalty_s", "stop_time_weight", "violation_penalty_s"} <= keys
    assert load_class("lookahead-v1").__module__ == "twin.apps.lookahead"  # outside planner/, which knows no simulator


def test_the_evaluator_says_in_one_line_that_it_has_no_twin(capsys):
    line = one_line(capsys, ["plan", "-s", "toybox", "-p", "lookahead-v1"])
    assert "kinematic evaluator has none" in line
    report = check_planner("lookahead-v1", [resolve("toybox")[0].product])
    assert report.runs == 0 and "only in the twin" in report.skipped[0]


def test_it_decides_among_the_bases_candidates_and_finishes_within_the_rules():
    s = _run("stackelberg_case2", FAST)
    assert s["finished"], s["end_reason"]
    assert s["unsafe_assignments"] == 0 and not s["violation_counts"].get("precedence")
    assert s["lookahead"]["branches"] > 0
    chosen = [r for r in s["rounds"] if r["decision"]]
    assert chosen
    # Every task once.
    done = [a["task"] for a in s["assignments"] if a["outcome"] == "done"]
    assert sorted(done) == sorted(set(done))


def test_deterministic():
    a, b = _run("stackelberg_case2", FAST, name="x"), _run("stackelberg_case2", FAST, name="x")
    strip = ("wall_s", "rtf", "planner_latency_ms", "setup_s", "rounds")
    assert {k: v for k, v in a.items() if k not in strip} == {k: v for k, v in b.items() if k not in strip}
    assert [r["decision"] for r in a["rounds"]] == [r["decision"] for r in b["rounds"]]


def test_on_generated_products():
    for family, n, seed in (("dense", 6, 1), ("mixed", 7, 2)):
        sc = generate_product(family, n, seed)
        _, cfg = resolve(sc, planner="lookahead-v1", params=FAST, logging=False, rerun=False)
        s = Twin(sc, cfg, run_id="g").run()
        assert s["finished"] and s["unsafe_assignments"] == 0, (family, s["end_reason"])


def test_branches_see_what_the_evaluator_cannot():
    """A branch from the pending round, rolled to the end, is exactly the run that takes that decision."""
    sc, cfg = resolve("product_c", planner="greedy-v1", logging=False, rerun=False)
    tw = Twin(sc, cfg, run_id="r")
    tw.keep_round_snapshot = True
    tw.pause_at_round = 14
    seen = {}

    def on_pause(t):
        if "kpis" in seen:
            return
        t.pause_at_round = None
        t.round_snapshot = t.snapshot()
        from twin.core.branch import branch_kpis

        seen["kpis"] = branch_kpis(t, [[Assignment("B3", "human"), Assignment("S2", "robot")],
                                       [Assignment("S2", "human")]])
        seen["t"] = t.n * t.h

    end = tw.run(on_pause=on_pause)
    as_recorded, other = seen["kpis"]
    assert as_recorded["finished"]
    assert as_recorded["makespan_to_go_s"] == pytest.approx(end["makespan_s"] - seen["t"], abs=1e-6)
    assert as_recorded["protective_stops"] >= 1  # the stop at 78.5 s that the evaluator never sees
    assert other["protective_stops"] < as_recorded["protective_stops"]
