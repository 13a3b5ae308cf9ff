"""Reaching, working and stand-by behaviour, through fmpy.simulate_fmu and FMU2Slave stepping."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import simulate_fmu

from twin.core.components.human import BODY_POINTS

V = 0.10  # default hand_speed, 001 Table 6
PEAK = 1.875 * V  # minimum-jerk peak over mean
START = np.array([0.75, 0.0, 0.10])
# (command time, target, rusted, work_time)
TASKS = [
    (0.5, (0.45, 0.12, 0.02), 0, 2.0),
    (10.0, (0.60, -0.20, 0.03), 1, 3.0),
    (20.0, (0.35, 0.05, 0.02), 0, 1.5),
]
OUTPUTS = ["hand_x", "hand_y", "hand_z", "hand_speed_now", "state", "tasks_done", "safety_range"]


def _input_table() -> np.ndarray:
    dtype = [
        ("time", np.float64),
        ("target_x", np.float64),
        ("target_y", np.float64),
        ("target_z", np.float64),
        ("command", np.int32),
        ("condition", np.int32),
        ("work_time", np.float64),
    ]
    rows = [(0.0, *TASKS[0][1], 0, 0, 2.0)]
    rows += [(t, *p, 1, c, w) for t, p, c, w in TASKS]
    return np.array(rows, dtype=dtype)


def _check_run(
    t: np.ndarray, pos: np.ndarray, speed: np.ndarray, state: np.ndarray, done: np.ndarray, sr: np.ndarray, h_max: float
) -> None:
    assert np.all(np.isfinite(pos))
    # Never faster than the min-jerk peak, by the FMU's own speed and by finite differences.
    assert speed.max() <= PEAK * (1 + 1e-9)
    fd = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(t)
    assert fd.max() <= PEAK * (1 + 1e-9)
    prev = START
    for k, (tc, target, rusted, _) in enumerate(TASKS):
        end = TASKS[k + 1][0] if k + 1 < len(TASKS) else t[-1] + 1
        seg = (t > tc) & (t < end)
        working = seg & (state == 2)
        assert working.any(), f"task {k} never worked on"
        # Reaches the target within 1 mm and holds it while working.
        assert np.linalg.norm(pos[working] - np.array(target), axis=1).max() < 1e-3
        # Arrives after about distance / hand_speed (the first move starts at rest at START;
        # later ones from the previous stand-by point).
        t_arrive = t[np.argmax(working)]
        d = np.linalg.norm(np.array(target) - prev)
        if k == 0:
            # (one step for sampling, one for when the master applies the new input)
            assert t_arrive - tc == pytest.approx(d / V, abs=2 * h_max + 1e-9)
        # The peak speed of the reach is the min-jerk 1.875 x mean, not less.
        moving = seg & (t < t_arrive)
        assert speed[moving].max() == pytest.approx(PEAK, rel=0.02)
        # SR2 exactly while working on a rusted screw (001 Sec. 3.1.2, Eq. 1).
        assert np.all(sr[working] == (0.25 if rusted else 0.15))
        assert np.all(sr[seg & (state != 2)] == 0.15)
        # The task counts once when the work ends; then finished (3) and stand-by (0).
        assert done[seg].max() == k + 1
        after = seg & (t > t[working][-1])
        assert set(np.unique(state[after])) <= {3, 0} and state[seg][-1] == 0
        prev = pos[seg][-1]
    # State sequence: 0 -> (1 -> 2 -> 3 -> 0) per task.
    collapsed = [int(s) for i, s in enumerate(state) if i == 0 or s != state[i - 1]]
    assert collapsed == [0] + [1, 2, 3, 0] * len(TASKS)


def test_simulate_fmu_with_input_table(fmu: Path) -> None:
    h = 0.01
    r = simulate_fmu(
        str(fmu),
        stop_time=30.0,
        step_size=h,
        input=_input_table(),
        output=OUTPUTS,
        start_values={"robot_x": 0.3, "robot_y": -0.25, "robot_z": 0.3},
    )
    pos = np.column_stack([r["hand_x"], r["hand_y"], r["hand_z"]])
    _check_run(r["time"], pos, r["hand_speed_now"], r["state"], r["tasks_done"], r["safety_range"], h)


def _step_raw(make_raw: Any, steps: np.ndarray, extra: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Step a bare FMU2Slave through TASKS with the given step sizes; one row per communication point."""
    s = make_raw()
    names = [*OUTPUTS, "standby_count", *extra]
    # Communication points: 0 and the running sums of the step list (the master's schedule).
    points = np.concatenate([[0.0], np.cumsum(steps)])
    rows = [[0.0, *s.get(*names)]]
    k = 0
    for n, h in enumerate(steps):
        t = points[n]
        while k < len(TASKS) and TASKS[k][0] <= t + 1e-12:
            _, p, c, w = TASKS[k]
            s.set(target_x=p[0], target_y=p[1], target_z=p[2], command=1, condition=c, work_time=w)
            k += 1
        s.slave.doStep(t, h)
        rows.append([points[n + 1], *s.get(*names)])
    arr = np.array(rows)
    return {name: arr[:, i] for i, name in enumerate(["time", *names])}


def test_fmu2slave_variable_steps(make_raw: Any) -> None:
    rng = np.random.default_rng(7)
    # Step sizes from 1 ms to 0.2 s, landing exactly on the command times.
    edges = [0.0] + [tc for tc, *_ in TASKS] + [30.0]
    steps = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        cuts = np.sort(rng.uniform(a, b, size=int((b - a) / 0.05)))
        grid = np.concatenate([[a], cuts, [b]])
        steps.extend(np.diff(grid)[np.diff(grid) > 0])
    steps = np.array(steps)
    r = _step_raw(make_raw, steps)
    pos = np.column_stack([r["hand_x"], r["hand_y"], r["hand_z"]])
    _check_run(r["time"], pos, r["hand_speed_now"], r["state"], r["tasks_done"], r["safety_range"], steps.max())


def test_events_do_not_depend_on_step_size(make_raw: Any) -> None:
    """Arrival and end of work land on their exact instants, so coarse and fine stepping agree, the body's
    points and velocities included."""
    body = tuple(f"{p}_{c}" for p in BODY_POINTS for c in ("x", "y", "z", "vx", "vy", "vz")) + ("lean", "reachable")
    fine = _step_raw(make_raw, np.full(3000, 0.01), body)
    coarse = _step_raw(make_raw, np.full(60, 0.5), body)
    idx = np.searchsorted(fine["time"], coarse["time"] - 1e-9)
    for name in ("hand_x", "hand_y", "hand_z", "tasks_done", "state", *body):
        np.testing.assert_allclose(coarse[name], fine[name][idx], atol=1e-9, err_msg=name)


def test_command_two_sends_to_standby_and_zero_holds(raw: Any) -> None:
    raw.set(target_x=0.40, target_y=0.10, target_z=0.02, command=1, work_time=5.0)
    h = 0.01
    n = 0

    def run(seconds: float) -> None:
        nonlocal n
        for _ in range(round(seconds / h)):
            raw.slave.doStep(n * h, h)
            n += 1

    run(1.0)
    assert raw.get("state") == [1]
    raw.set(command=0)  # 0 gives no new order: the reach goes on
    run(4.0)
    assert raw.get("state") == [2]
    raw.set(command=2)  # abandon the work, go to stand-by
    run(0.02)
    assert raw.get("state", "tasks_done") == [1, 0]
    run(3.0)
    state, done, count = raw.get("state", "tasks_done", "standby_count")
    assert (state, done, count) == (0, 0, 1)
    x, y, sx, sy = raw.get("hand_x", "hand_y", "standby_x", "standby_y")
    assert math.hypot(x - sx, y - sy) < 1e-12
    # Same target, command back to 1: a rising change starts the task again.
    raw.set(command=1)
    run(8.0)
    assert raw.get("tasks_done") == [1]
