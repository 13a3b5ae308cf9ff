"""Event-driven stepping against the lock-step reference: same decisions at the same simulated times."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

from twin.core.components.human import HumanFMU, fmu_path
from twin.core.config import resolve
from twin.core.metrics import deterministic_view
from twin.core.orchestrator import Twin

sys.path.insert(0, str(Path(__file__).parent))
from mcap_log import messages  # noqa: E402


def _run(scenario: str, planner: str, lockstep: bool, out: Path | None = None) -> dict:
    sc, cfg = resolve(scenario, planner=planner, lockstep=lockstep, logging=out is not None, rerun=False)
    return Twin(sc, cfg, out_dir=out, run_id=f"{scenario}-{planner}").run()


def _plan(s: dict) -> list[tuple[str, str, str]]:
    return [(a["task"], a["worker"], a["outcome"]) for a in s["assignments"]]


@pytest.fixture(scope="module", params=[("toybox", "greedy-v1"), ("hdd", "greedy-v1"), ("toybox", "rhc-v1"),
                                        ("hdd", "rhc-v1")], ids=lambda p: f"{p[0]}-{p[1]}")
def pair(request):
    scenario, planner = request.param
    return _run(scenario, planner, lockstep=True), _run(scenario, planner, lockstep=False)


def test_event_driven_matches_lockstep(pair) -> None:
    lock, event = pair
    assert lock["finished"] and event["finished"]
    assert _plan(event) == _plan(lock)  # same assignments, order, workers and outcomes
    assert event["makespan_s"] == pytest.approx(lock["makespan_s"], rel=0.01)
    assert abs(event["min_separation_m"] - lock["min_separation_m"]) <= 0.005
    assert event["protective_stops"] == lock["protective_stops"]
    assert event["safety_index"] == pytest.approx(lock["safety_index"], rel=0.01)
    # Decisions are taken at the same simulated times: the master never steps past an event.
    assert [r["t_s"] for r in event["rounds"]] == [r["t_s"] for r in lock["rounds"]]
    assert [(a["start_s"], a["end_s"]) for a in event["assignments"]] == \
        [(a["start_s"], a["end_s"]) for a in lock["assignments"]]
    assert event["idle_time_s"] == lock["idle_time_s"]


def test_event_driven_runs_only_the_steps_that_change_something(pair) -> None:
    """The saving, counted: the components are stepped far less often than in lock-step, on the same clock."""
    lock, event = pair
    lw, ew = lock["work"], event["work"]
    assert lw["macro_steps"] == ew["macro_steps"] == lw["executed_steps"] and lw["skipped_stretches"] == 0
    assert lw["physics_steps"] == lw["macro_steps"] * 5 and lw["fmu_steps"] == lw["can_exchanges"] == lw["macro_steps"]
    assert ew["executed_steps"] < lw["executed_steps"] and ew["skipped_stretches"] > 0
    # Quiescent arm, resting hand, CAN frames only when due: each at least twice as rare as in lock-step.
    for key in ("physics_steps", "fmu_steps", "can_exchanges"):
        assert 2 * ew[key] < lw[key], key


def test_event_driven_is_deterministic() -> None:
    a = _run("toybox", "greedy-v1", lockstep=False)
    b = _run("toybox", "greedy-v1", lockstep=False)
    assert deterministic_view(a) == deterministic_view(b)


def _task_colours(path: Path) -> list[tuple]:
    """The task spheres' colours of each /scene message, consecutive repeats dropped."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    out: list[tuple] = []
    for _topic, _t, data in messages(path, ["/scene"]):
        up = SceneUpdate()
        up.ParseFromString(data)
        key = tuple((s.color.r, s.color.g, s.color.b) for s in up.entities[0].spheres)
        if not out or out[-1] != key:
            out.append(key)
    return out


def test_recording_follows_change(tmp_path) -> None:
    """Frames only while something moves, a full frame first and every change of task state on record;
    the log spans the same timeline as lock-step."""
    lock = _run("toybox", "greedy-v1", lockstep=True, out=tmp_path / "lock")
    event = _run("toybox", "greedy-v1", lockstep=False, out=tmp_path / "event")
    logs = {k: tmp_path / k / "run.mcap" for k in ("lock", "event")}
    tf = {k: [t for _, t, _ in messages(p, ["/tf"])] for k, p in logs.items()}
    assert 0 < len(tf["event"]) < len(tf["lock"])
    assert tf["event"][0] == tf["lock"][0]  # the first full frame at the same time
    assert set(tf["event"]) <= set(tf["lock"])  # on the same 20 Hz grid
    assert _task_colours(logs["event"]) == _task_colours(logs["lock"])  # every change of state, in order
    hu = {k: [t for _, t, _ in messages(p, ["/human"])] for k, p in logs.items()}
    assert 0 < len(hu["event"]) < len(hu["lock"])
    ev_t = {k: [t for _, t, _ in messages(p, ["/events"])] for k, p in logs.items()}
    assert ev_t["event"] == ev_t["lock"]  # the same timeline of events, to the end of the run
    assert lock["makespan_s"] == event["makespan_s"]


def test_fmu_next_event_lands_a_long_step_on_the_phase_end() -> None:
    """``next_event_s`` is where the phase ends: one long step up to the 10 ms step that contains it gives
    what 10 ms steps give, and that step ends the work at the same instant."""
    def fmu():
        f = HumanFMU(fmu_path(), instance_name="h", parameters={"seed": 3})
        f.set_inputs(target_x=0.6, target_y=0.1, target_z=0.05, work_time=2.0, command=1)
        return f

    a, b = fmu(), fmu()
    assert a.outputs().next_event_s >= 1e29  # at rest, no order yet
    t = 0.0
    while a.outputs().state != 2:  # reach the task in 10 ms steps
        a.do_step(t, 0.01)
        b.do_step(t, 0.01)
        t = round(t + 0.01, 9)
    end = a.outputs().next_event_s
    assert t < end < t + 3.0 and a.outputs().hand_speed_now == 0.0
    t_last = round((math.ceil(end / 0.01 - 1e-6) - 1) * 0.01, 9)  # start of the step containing the end
    b.do_step(t, t_last - t)
    while t < t_last:
        a.do_step(t, 0.01)
        t = round(t + 0.01, 9)
    assert a.outputs() == pytest.approx(b.outputs(), abs=1e-12) and a.outputs().tasks_done == 0
    a.do_step(t_last, 0.01)
    b.do_step(t_last, 0.01)
    oa, ob = a.outputs(), b.outputs()
    assert oa.tasks_done == ob.tasks_done == 1 and oa.state == ob.state == 3
    assert oa == pytest.approx(ob, abs=1e-9)
    assert oa.next_event_s > end  # now the drift to stand-by
    a.terminate()
    b.terminate()
