"""``/supervisor/whatif`` through the live server: the pending decision's alternatives, forked and rolled on."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from live_wait import approve_rest, next_pending, start_live, stop  # noqa: E402
from mcap_log import events  # noqa: E402

from twin.live.client import FoxgloveClient  # noqa: E402


def test_whatif_answers_with_each_branch_and_the_proposed_one_is_the_future(tmp_path):
    out = tmp_path / "run"
    proc, url = start_live(out, "--speed", "0", "--supervise", "--supervise-timeout", "120")
    seen: set[int] = set()
    try:
        c = FoxgloveClient(url, name="what-if supervisor")
        c.subscribe("/supervisor/pending")
        p = next_pending(c, seen)
        assert "/supervisor/whatif" in c.services
        c.call("/supervisor/approve", {"round": p["round"]})
        p = next_pending(c, seen)  # round 2
        asked = c.call("/supervisor/whatif", {"round": p["round"]})
        bad = c.call("/supervisor/whatif", {"round": p["round"],
                                            "alternatives": [[{"task": "nope", "worker": "robot"}]]})
        wrong_round = c.call("/supervisor/whatif", {"round": p["round"] + 5})
        horizon = c.call("/supervisor/whatif", {"round": p["round"], "horizon_s": 3.0})
        fork_t = p["t_s"]
        c.call("/supervisor/approve", {"round": p["round"]})
        approve_rest(c, seen)
        c.close()
        proc.wait(120)
    finally:
        stop(proc)
    assert proc.returncode == 0, proc.stderr.read()
    assert asked["ok"], asked
    branches = asked["branches"]
    proposed = branches[0]
    assert len(branches) == 1 + len(proposed["assignments"])  # as proposed, then each assignment left out
    assert all(b["finished"] for b in branches)
    summary = json.loads((out / "summary.json").read_text())
    # The run approved what was proposed: its future is the first branch, to the hundredth of a second.
    assert abs(proposed["makespan_to_go_s"] - (summary["makespan_s"] - fork_t)) < 1e-6
    assert proposed["protective_stops"] <= summary["protective_stops"]
    assert not bad["ok"] and "not_in_pool" in bad["detail"]
    assert not wrong_round["ok"] and "not the pending round" in wrong_round["detail"]
    assert horizon["ok"] and all(b["end"] == "horizon" or b["finished"] for b in horizon["branches"])
    sup = [e for e in events(out / "run.mcap") if e["kind"] == "supervisor" and e["action"] == "whatif"]
    assert [e["accepted"] for e in sup] == [True, False, False, True]
    assert summary["supervisor"]["whatif"] == {"asked": 2, "refused": 2}
    assert summary["supervisor"]["interventions"] == summary["supervisor"]["by_action"].get("approve", 0)


def test_a_policy_vetoes_what_the_twin_says_leads_to_a_stop():
    from twin.live.policy import plan_requests, policy_from_dict

    pol = policy_from_dict({"name": "foresight", "default": "approve", "rule": [
        {"when": "whatif_fewer_stops", "horizon_s": 30.0, "then": "veto"}]}, "foresight.toml")
    pending = {"round": 14, "t_s": 78.42, "hand": [0, 0, 0], "tool": [1, 0, 0], "separation_m": 1.0,
               "assignments": [{"task": "B3", "worker": "human", "position": [0, 0, 0], "decided": False},
                               {"task": "S2", "worker": "robot", "position": [0, 0, 0], "decided": False}],
               "whatif": [{"protective_stops": 1}, {"protective_stops": 1}, {"protective_stops": 0}]}
    reqs = plan_requests(pol, pending, set())
    assert ("/supervisor/veto", {"round": 14, "task": "S2"}) in [(s, r) for s, r, _ in reqs]
    assert ("/supervisor/approve", {"round": 14, "task": "B3"}) in [(s, r) for s, r, _ in reqs]
    # Without the twin's answer the rule does not fire: the default decides.
    del pending["whatif"]
    assert [s for s, _, _ in plan_requests(pol, pending, set())] == ["/supervisor/approve"] * 2
