"""The operator's whole body: the hand unchanged, the anthropometry, the arm IK, lean and stepping, velocities,
step-size independence, FMU state, Fitts-type reaches, and a second FMI importer (tests/fmus/fmi2_master.c)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.model_description import read_model_description
from hand_scenario import PLAN, REFERENCE, RUNS, digest, trace
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from twin.core.components.human import (
    ANTHROPOMETRY_NAMES,
    BODY_OUTPUT_NAMES,
    BODY_POINTS,
    HumanFMU,
    HumanFMUError,
    HumanOutputs,
    Posture,
    fmu_path,
)

P = {name: k for k, name in enumerate(BODY_POINTS)}
# Winter (2009), Fig. 4.1: fractions of stature.
FRACTIONS = {
    "upper_arm_length": 0.186,
    "forearm_length": 0.146,
    "hand_length": 0.108,
    "shoulder_width": 0.259,
    "hip_width": 0.191,
    "trunk_length": 0.818 - 0.530,
    "neck_length": 0.936 - 0.818,
    "hip_height": 0.530,
    "shoulder_height": 0.818,
}
STANCE = np.array([1.15, 0.0])
FLOOR = -0.75


def _side(handedness: int) -> str:
    return "left" if handedness else "right"


def _run_window(
    human: HumanFMU, h: float, first: int, last: int, plan: list[tuple[int, dict]] = PLAN
) -> dict[str, np.ndarray]:
    """Steps ``first .. last - 1`` of ``plan`` (given in 10 ms step indices) at step size ``h``: every step's
    hand, state, body and posture."""
    at = {round(n * 0.01 / h): inputs for n, inputs in plan}
    hands, states, bodies, postures = [], [], [], []
    for n in range(first, last):
        if n in at:
            human.set_inputs(**at[n])
        human.do_step(n * h, h)
        out = human.outputs()
        hands.append(out.hand)
        states.append(out.state)
        bodies.append(human.body())
        postures.append(human.posture())
    return {
        "time": (np.arange(first, last) + 1) * h,
        "hand": np.array(hands),
        "state": np.array(states),
        "body": np.array(bodies),
        "posture": np.array(postures, dtype=float),
    }


def _run_plan(human: HumanFMU, h: float, steps: int, plan: list[tuple[int, dict]] = PLAN) -> dict[str, np.ndarray]:
    return _run_window(human, h, 0, steps, plan)


# --------------------------------------------------------------------------- the hand stays as it was


def _first_difference(run: str, got: list[HumanOutputs]) -> str:
    samples = json.loads(REFERENCE.read_text())[run]["samples"]
    for n, values in samples.items():
        want = [float.fromhex(v) if isinstance(v, str) else v for v in values]
        if list(got[int(n)]) != want:
            return f"step {n}: {got[int(n)]} != {want}"
    return "only between the samples"


@pytest.mark.parametrize("run", list(RUNS))
def test_hand_outputs_are_bit_identical_to_the_hand_only_model(fmu: Path, run: str) -> None:
    """reach_model 0 (the default): every hand output of every step has the hand-only model's exact bits."""
    ref = json.loads(REFERENCE.read_text())[run]
    got = trace(fmu, run)
    assert digest(got) == ref["sha256"], _first_difference(run, got)


def test_body_parameters_do_not_touch_the_hand(fmu: Path) -> None:
    """The body follows the hand and never feeds back: another stature, side, stance or lean limit leaves the
    hand outputs bit for bit as they were (reach_model 0)."""
    ref = json.loads(REFERENCE.read_text())["defaults"]["sha256"]
    extra = dict(
        reach_model=0,
        stature=1.55,
        handedness=1,
        stance_x=1.3,
        stance_y=0.2,
        facing=3.0,
        max_lean=0.2,
        max_step=0.1,
        floor_z=-0.9,
    )
    assert digest(trace(fmu, "defaults", extra)) == ref


# --------------------------------------------------------------------------- anthropometry and interface


@pytest.mark.parametrize("stature", [1.40, 1.75, 2.10])
def test_anthropometry_from_stature(fmu: Path, stature: float) -> None:
    with HumanFMU(fmu, "a", {"stature": stature}) as human:
        a = human.anthropometry()
    assert list(a) == list(ANTHROPOMETRY_NAMES)
    for name, frac in FRACTIONS.items():
        assert a[name] == pytest.approx(frac * stature, rel=1e-12), name
    arm = (0.186 + 0.146 + 0.108) * stature
    assert a["reach_max"] == pytest.approx(0.98 * arm, rel=1e-12)
    ua, fh = 0.186 * stature, (0.146 + 0.108) * stature
    assert a["reach_min"] == pytest.approx(math.sqrt(ua**2 + fh**2 - 2 * ua * fh * math.cos(math.radians(35))))


def test_body_value_references_are_contiguous(fmu: Path) -> None:
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert [vr[n] for n in BODY_OUTPUT_NAMES] == list(range(200, 200 + 7 * len(BODY_POINTS)))
    assert len({v.valueReference for v in md.modelVariables if v.type == "Real"}) == sum(
        v.type == "Real" for v in md.modelVariables
    )


def test_adapter_body_accessors(fmu: Path) -> None:
    with HumanFMU(fmu, "b") as human:
        human.set_inputs(target=(0.3, 0.4, 0.05), command=1)
        human.do_step(0.0, 2.0)
        body, speeds, posture = human.body(), human.body_speeds(), human.posture()
        again = human.body()
        assert body is not again and np.array_equal(body, again)  # a fresh array every call
        body[:] = 0.0
        assert not np.array_equal(human.body(), body)  # not a view of the adapter's buffer
        out = human.outputs()
        names = BODY_OUTPUT_NAMES[: 6 * len(BODY_POINTS)]
        assert np.array_equal(again.ravel(), np.array(human.get(*names)))
    assert again.shape == (12, 6) and speeds.shape == (12,)
    np.testing.assert_allclose(speeds, np.linalg.norm(again[:, 3:], axis=1), rtol=1e-15)
    assert isinstance(posture, Posture) and posture.reachable == 1 and posture.reach_deficit == 0.0
    assert np.array_equal(again[P["right_hand"], :3], out.hand)
    assert speeds[P["right_hand"]] == pytest.approx(out.hand_speed_now, rel=1e-12)
    with pytest.raises(HumanFMUError, match="after terminate"):
        human.body()


def test_new_parameters_are_checked(fmu: Path, make_raw: Any) -> None:
    from fmpy.fmi1 import FMICallException

    for bad in (
        {"stature": 1.3},
        {"stature": 2.2},
        {"handedness": 2},
        {"reach_model": -1},
        {"max_lean": 1.3},
        {"fitts_w": 0.0},
        {"peak_speed": 0.0},
        {"floor_z": 0.5},
    ):
        with pytest.raises(FMICallException, match="fmi2Set"):
            make_raw(parameters=bad)
    with pytest.raises(HumanFMUError, match="floor_z must lie below ws_z_min"):
        HumanFMU(fmu, "p", {"floor_z": 0.0})
    with pytest.raises(HumanFMUError, match="shoulders"):
        HumanFMU(fmu, "p", {"floor_z": -1.2, "stature": 1.4})
    raw = make_raw()
    with pytest.raises(FMICallException):
        raw.slave.setReal([raw.vr["upper_arm_length"]], [0.3])
    assert "is a calculated parameter and cannot be set" in raw.messages[-1][1]
    with pytest.raises(FMICallException):
        raw.slave.setReal([raw.vr["right_hand_x"]], [0.3])
    assert "is an output" in raw.messages[-1][1]


# --------------------------------------------------------------------------- kinematics


def _chain(body: np.ndarray, side: str) -> tuple[float, float, float]:
    s, e, w, h = (body[P[f"{side}_{j}"], :3] for j in ("shoulder", "elbow", "wrist", "hand"))
    return float(np.linalg.norm(e - s)), float(np.linalg.norm(w - e)), float(np.linalg.norm(h - w))


def _lengths(body: np.ndarray) -> dict[str, float]:
    """Every rigid distance of the stick figure, for one (12, 6) body."""
    out = {}
    for side in ("left", "right"):
        out[f"{side}_upper_arm"], out[f"{side}_forearm"], out[f"{side}_hand"] = _chain(body, side)
    p = {n: body[k, :3] for n, k in P.items()}
    out["shoulders"] = float(np.linalg.norm(p["left_shoulder"] - p["right_shoulder"]))
    out["trunk"] = float(np.linalg.norm(p["neck"] - p["pelvis"]))
    out["neck"] = float(np.linalg.norm(p["head"] - p["neck"]))
    out["chest"] = float(np.linalg.norm(p["chest"] - p["pelvis"]))
    return out


def _expected_lengths(a: dict[str, float], stature: float) -> dict[str, float]:
    out = {}
    for side in ("left", "right"):
        out[f"{side}_upper_arm"] = a["upper_arm_length"]
        out[f"{side}_forearm"] = a["forearm_length"]
        out[f"{side}_hand"] = a["hand_length"]
    out["shoulders"] = a["shoulder_width"]
    out["trunk"] = a["trunk_length"]
    out["neck"] = a["neck_length"]
    out["chest"] = (0.720 - 0.530) * stature
    return out


@pytest.mark.parametrize("handedness", [0, 1])
@pytest.mark.parametrize("stature", [1.45, 1.75, 2.05])
def test_ik_reaches_random_targets_over_the_table(fmu: Path, stature: float, handedness: int) -> None:
    """Targets over the table: reachable ones end the shoulder-elbow-wrist-hand chain on the hand (1 mm, and
    in fact exactly); the others leave the arm stretched toward the target at reach_max."""
    rng = np.random.default_rng(int(stature * 100) + handedness)
    targets = np.column_stack([rng.uniform(0.0, 1.0, 60), rng.uniform(-0.6, 0.6, 60), rng.uniform(0.0, 0.4, 60)])
    side, other = _side(handedness), _side(1 - handedness)
    reached = 0
    with HumanFMU(fmu, "ik", {"stature": stature, "handedness": handedness}) as human:
        a = human.anthropometry()
        want = _expected_lengths(a, stature)
        t = 0.0
        for target in targets:
            human.set_inputs(target=tuple(target), command=3)  # step aside there and rest
            human.do_step(t, 60.0)
            t += 60.0
            body, posture, hand = human.body(), human.posture(), np.array(human.outputs().hand)
            assert np.array_equal(hand, target)
            got = _lengths(body)
            for name in want:
                assert got[name] == pytest.approx(want[name], abs=1e-9), name
            shoulder = body[P[f"{side}_shoulder"], :3]
            if posture.reachable:
                reached += 1
                assert np.linalg.norm(body[P[f"{side}_hand"], :3] - target) < 1e-3
                assert np.array_equal(body[P[f"{side}_hand"], :3], hand)
                # (reach_max plus a nanometre of rounding allowance)
                assert a["reach_min"] - 2e-9 <= np.linalg.norm(target - shoulder) <= a["reach_max"] + 2e-9
            else:
                # The arm points at the target, its hand on the reach shell.
                d = np.linalg.norm(target - shoulder)
                tip = body[P[f"{side}_hand"], :3]
                assert np.linalg.norm(tip - shoulder) == pytest.approx(a["reach_max"], abs=1e-9)
                np.testing.assert_allclose((tip - shoulder) / a["reach_max"], (target - shoulder) / d, atol=1e-9)
                assert posture.reach_deficit == pytest.approx(d - a["reach_max"], abs=1e-9)
                assert posture.lean == pytest.approx(0.75) or abs(posture.stance_now_y) == pytest.approx(0.6)
            # The resting hand hangs below its shoulder, near the trunk.
            rest = body[P[f"{other}_hand"], :3]
            assert rest[2] < body[P[f"{other}_shoulder"], 2] - 0.5 * a["upper_arm_length"]
    assert reached >= 0.6 * len(targets)


SCENARIO_PARAMS = [
    {},
    {"handedness": 1, "stature": 1.55},
    {"stature": 2.0, "reach_model": 1, "facing": 3.0, "stance_y": 0.1},
    {"facing": math.pi / 2, "stance_x": 0.5, "stance_y": -0.75, "max_step": 0.3},
]


@pytest.mark.parametrize("params", SCENARIO_PARAMS)
def test_segment_lengths_stay_constant_over_a_run(fmu: Path, params: dict) -> None:
    """Reaches, work, drift, command 2, step-asides, leaning, stepping and out-of-reach targets: the segments
    of both arms, the shoulder line and the trunk keep their lengths to 1e-9."""
    stature = params.get("stature", 1.75)
    with HumanFMU(fmu, "len", params) as human:
        want = _expected_lengths(human.anthropometry(), stature)
        r = _run_plan(human, 0.02, 5000)
    worst = {name: 0.0 for name in want}
    for body in r["body"]:
        for name, value in _lengths(body).items():
            worst[name] = max(worst[name], abs(value - want[name]))
    assert max(worst.values()) < 1e-9, worst
    post = r["posture"]
    lean, stance = post[:, 0], post[:, 2:4]
    assert lean.max() > 0.3 and lean.min() >= 0.0
    assert np.ptp(stance, axis=0).max() > 0.05  # the operator stepped
    assert set(r["state"]) == {0, 1, 2, 3}
    assert np.all(np.isfinite(r["body"]))


def test_working_hand_is_the_hand(fmu: Path) -> None:
    for handedness in (0, 1):
        with HumanFMU(fmu, "w", {"handedness": handedness}) as human:
            r = _run_plan(human, 0.02, 5000)
        k = P[f"{_side(handedness)}_hand"]
        reachable = r["posture"][:, 5] == 1
        assert 0.5 < reachable.mean() < 1.0  # the plan's far corners are out of reach
        assert np.array_equal(r["body"][reachable, k, :3], r["hand"][reachable])
        # Out of reach: the hand point lies reach_deficit short of the hand.
        gap = np.linalg.norm(r["body"][~reachable, k, :3] - r["hand"][~reachable], axis=1)
        np.testing.assert_allclose(gap, r["posture"][~reachable, 4], atol=1e-9)
        assert np.all(r["posture"][reachable, 4] == 0.0)


def test_lean_then_step(fmu: Path) -> None:
    """A far target makes the trunk lean (0 < lean <= max_lean); farther along the edge the stance moves along
    the lateral axis (<= max_step), perpendicular to facing; a near one needs neither."""

    def settle(human: HumanFMU, target: tuple[float, float, float], t: float) -> tuple[Posture, np.ndarray]:
        human.set_inputs(target=target, command=3)
        human.do_step(t, 60.0)
        return human.posture(), human.body()

    with HumanFMU(fmu, "ls") as human:
        near, _ = settle(human, (0.85, 0.05, 0.1), 0.0)
        assert near.lean == 0.0 and near.stance == (1.15, 0.0) and near.reachable
        lean_only, body = settle(human, (0.35, 0.1, 0.0), 60.0)
        assert 0.0 < lean_only.lean <= 0.75 and lean_only.stance == (1.15, 0.0) and lean_only.reachable
        # Leaning toward the target: the neck moved toward it, horizontally.
        assert body[P["neck"], 0] < 1.15 - 0.1
        step, _ = settle(human, (0.4, 0.9, 0.0), 120.0)
        assert step.reachable and step.lean == pytest.approx(0.75, abs=1e-6)
        assert step.stance_now_x == 1.15 and 0.0 < step.stance_now_y <= 0.6  # right-handed: steps to +y (its right)
        beyond, _ = settle(human, (0.0, -0.9, 0.0), 180.0)
        assert not beyond.reachable and beyond.reach_deficit > 0.0
        assert beyond.stance_now_y == pytest.approx(-0.6) and beyond.lean == pytest.approx(0.75)
    with HumanFMU(fmu, "rigid", {"max_lean": 0.0, "max_step": 0.0}) as human:
        far, _ = settle(human, (0.35, 0.1, 0.0), 0.0)
        assert far.lean == 0.0 and far.stance == (1.15, 0.0) and not far.reachable
    # Facing +y from the table's -y edge: the steps go along x.
    with HumanFMU(fmu, "turned", {"facing": math.pi / 2, "stance_x": 0.0, "stance_y": -0.75}) as human:
        p, body = settle(human, (1.3, -0.45, 0.0), 0.0)
        assert p.stance_now_y == pytest.approx(-0.75, abs=1e-12) and 0.0 < p.stance_now_x <= 0.6 and p.reachable
        assert body[P["right_shoulder"], 0] > body[P["left_shoulder"], 0]  # facing +y, the right is +x


def test_lean_is_continuous_and_bounded_along_a_reach(fmu: Path) -> None:
    with HumanFMU(fmu, "c") as human:
        r = _run_plan(human, 0.01, 3000, [(0, dict(target=(0.25, 0.5, 0.0), command=1, work_time=100.0))])
    lean, stance_y = r["posture"][:, 0], r["posture"][:, 3]
    assert lean.max() <= 0.75 and lean.max() > 0.5
    assert np.abs(np.diff(lean)).max() < 0.01 and np.abs(np.diff(stance_y)).max() < 0.01
    speeds = np.linalg.norm(r["body"][:, :, 3:], axis=2)
    assert speeds.max() < 0.5  # no part of the body outruns the hand by much (hand peak 0.1875 m/s)


# --------------------------------------------------------------------------- time: steps, velocities, state

TASKS = [  # (command time, target, rusted, work_time): as in test_fmu_motion, with a far one
    (0.5, (0.45, 0.12, 0.02), 0, 2.0),
    (10.0, (0.30, 0.75, 0.03), 1, 3.0),
    (20.0, (0.35, -0.45, 0.02), 0, 1.5),
]


def _step_raw(make_raw: Any, h: float, n: int, params: dict) -> dict[str, np.ndarray]:
    s = make_raw(parameters=params)
    names = [*BODY_OUTPUT_NAMES, *Posture._fields]
    rows = []
    k = 0
    for i in range(n):
        t = i * h
        while k < len(TASKS) and TASKS[k][0] <= t + 1e-12:
            _, p, c, w = TASKS[k]
            s.set(target_x=p[0], target_y=p[1], target_z=p[2], command=1, condition=c, work_time=w)
            k += 1
        s.slave.doStep(t, h)
        rows.append([t + h, *s.get(*names)])
    arr = np.array(rows)
    return {name: arr[:, j] for j, name in enumerate(["time", *names])}


@pytest.mark.parametrize("params", [{}, {"handedness": 1, "reach_model": 1, "stature": 1.6}])
def test_body_does_not_depend_on_step_size(make_raw: Any, params: dict) -> None:
    fine = _step_raw(make_raw, 0.01, 3000, params)
    coarse = _step_raw(make_raw, 0.5, 60, params)
    idx = np.searchsorted(fine["time"], coarse["time"] - 1e-9)
    assert np.abs(coarse["time"] - fine["time"][idx]).max() < 1e-9
    for name in (*BODY_OUTPUT_NAMES, *Posture._fields):
        np.testing.assert_allclose(coarse[name], fine[name][idx], atol=1e-9, rtol=0, err_msg=name)


@pytest.mark.parametrize("params", [{}, {"reach_model": 1}, {"handedness": 1, "stature": 1.5}])
def test_velocities_match_finite_differences(fmu: Path, params: dict) -> None:
    """Central differences of the positions (1 ms steps) match the reported velocities along reaches with
    lean, twist and steps (all within reach, where the pose map is smooth)."""
    h = 0.001
    y = -1.0 if params.get("handedness") else 1.0  # a left hand reaches as far to the left
    plan = [
        (0, dict(target=(0.30, 0.80 * y, 0.00), command=1, work_time=0.5)),
        (1500, dict(target=(0.45, -0.40 * y, 0.10))),  # a new target mid-reach
        (3000, dict(target=(0.80, 0.10 * y, 0.20), work_time=0.2)),
    ]
    with HumanFMU(fmu, "fd", params) as human:
        r = _run_plan(human, h, 45000, plan)
    assert np.all(r["posture"][:, 5] == 1)
    pos, vel = r["body"][:, :, :3], r["body"][:, :, 3:]
    fd = (pos[2:] - pos[:-2]) / (2 * h)
    err = np.abs(fd - vel[1:-1])
    scale = max(1.0, np.abs(vel).max())
    assert err.max() < 5e-3 * scale, err.max()
    assert np.median(err) < 1e-6
    assert np.abs(vel).max() > 0.05


def test_state_restore_continues_identically_body_included(fmu: Path) -> None:
    params = {"handedness": 1, "reach_model": 1, "stature": 1.68, "speed_sigma": 0.2}
    with HumanFMU(fmu, "s", params) as human:
        _run_window(human, 0.02, 0, 700)
        snap = human.get_state()
        blob = human.serialize()
        first = _run_window(human, 0.02, 700, 2700)
        human.set_state(snap)
        human.set_inputs(command=3, target=(0.9, 0.5, 0.5))  # another branch in between must not leak
        _run_window(human, 0.02, 700, 1000)
        human.set_state(snap)
        again = _run_window(human, 0.02, 700, 2700)
    with HumanFMU(fmu, "fresh", {"seed": 99}) as other:  # other parameters: all of it comes from the blob
        other.set_state(blob)
        restored = _run_window(other, 0.02, 700, 2700)
    assert np.ptp(first["posture"][:, 0]) > 0.1  # the continuation moves the body
    for got in (again, restored):
        for key in ("hand", "state", "body", "posture"):
            assert np.array_equal(got[key], first[key]), key


# --------------------------------------------------------------------------- Fitts-type reaches


FITTS = {"fitts_a": 0.10, "fitts_b": 0.12, "fitts_w": 0.02, "peak_speed": 1.5}


def _fitts_time(d: float) -> float:
    return max(
        FITTS["fitts_a"] + FITTS["fitts_b"] * math.log2(1 + d / FITTS["fitts_w"]), 1.875 * d / FITTS["peak_speed"]
    )


@pytest.mark.parametrize("distance", [0.05, 0.3, 0.6, 1.0])
def test_fitts_reach_time_and_peak_speed(fmu: Path, distance: float) -> None:
    start = np.array([0.75, 0.0, 0.10])
    target = start + distance * np.array([-0.6, 0.8, 0.0])
    expected = _fitts_time(distance)
    h = 0.0005
    with HumanFMU(fmu, "f", {"reach_model": 1}) as human:
        human.set_inputs(target=tuple(target), command=1, work_time=5.0)
        human.do_step(0.0, h)
        assert human.outputs().next_event_s == pytest.approx(expected, abs=1e-12)
        peak, n = 0.0, 1
        while n * h < expected + 2 * h:
            human.do_step(n * h, h)
            n += 1
            peak = max(peak, human.outputs().hand_speed_now)
        out = human.outputs()
    assert out.state == 2 and np.allclose(out.hand, target, atol=1e-12)
    assert peak == pytest.approx(1.875 * distance / expected, rel=1e-4)
    assert peak <= FITTS["peak_speed"] * (1 + 1e-9)
    if distance == 1.0:  # the cap binds: the peak is peak_speed itself
        assert peak == pytest.approx(FITTS["peak_speed"], rel=1e-4)


def test_fitts_applies_to_retreat_and_step_aside_not_to_the_drift(fmu: Path) -> None:
    with HumanFMU(fmu, "f", {"reach_model": 1, "hand_speed": 0.1}) as human:
        human.set_inputs(target=(0.75, 0.0, 0.10), command=3)  # already there: nothing to move
        human.do_step(0.0, 0.01)
        assert human.outputs().state == 0
        human.set_inputs(target=(0.45, 0.0, 0.10), command=3)  # step aside 0.3 m
        human.do_step(0.01, 0.01)
        assert human.outputs().next_event_s == pytest.approx(0.01 + _fitts_time(0.3), abs=1e-12)
        human.do_step(0.02, 2.0)
        human.set_inputs(target=(0.45, 0.30, 0.10), command=1, work_time=1.0)
        human.do_step(2.02, 0.01)
        t_arrive = human.outputs().next_event_s
        assert t_arrive == pytest.approx(2.02 + _fitts_time(0.3), abs=1e-12)
        human.do_step(2.03, t_arrive - 2.03)
        work_end = human.outputs().next_event_s
        human.do_step(t_arrive, work_end - t_arrive + 1e-6)  # the work ends: drift to stand-by
        o = human.outputs()
        assert o.state == 3
        drift = np.linalg.norm(np.array(o.standby) - np.array([0.45, 0.30, 0.10]))
        assert o.next_event_s - work_end == pytest.approx(drift / 0.1, rel=1e-9)  # hand_speed, not Fitts


def test_fitts_retarget_lengthening(fmu: Path) -> None:
    """A new target mid-reach: Fitts time of the remaining distance plus 0.5 s x 1.875 |v| / peak_speed."""
    with HumanFMU(fmu, "f", {"reach_model": 1}) as human:
        human.set_inputs(target=(0.15, 0.0, 0.10), command=1, work_time=5.0)
        human.do_step(0.0, 0.2)
        o = human.outputs()
        new = np.array([0.5, 0.4, 0.05])
        human.set_inputs(target=tuple(new))
        human.do_step(0.2, 0.01)
        d = float(np.linalg.norm(new - np.array(o.hand)))
        extra = 0.5 * 1.875 * o.hand_speed_now / 1.5
        assert human.outputs().next_event_s == pytest.approx(0.2 + _fitts_time(d) + extra, abs=1e-12)


# --------------------------------------------------------------------------- a second importer


MASTER_SOURCE = Path(__file__).with_name("fmi2_master.c")


@pytest.fixture(scope="module")
def master(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import fmpy

    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not installed")
    exe = tmp_path_factory.mktemp("master") / "fmi2_master"
    include = Path(fmpy.__file__).resolve().parent / "c-code"
    cmd = [
        gcc,
        "-std=c99",
        "-O2",
        "-Wall",
        "-Wextra",
        "-Wpedantic",
        "-Werror",
        f"-I{include}",
        str(MASTER_SOURCE),
        "-ldl",
        "-o",
        str(exe),
    ]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def _script(
    md: Any,
    params: dict,
    plan: list[tuple[int, dict]],
    h: float,
    n: int,
    outputs: list[str],
    reload_at: list[int],
    clock: str = "run",
) -> str:
    var = {v.name: v for v in md.modelVariables}

    def line(prefix: str, name: str, value: float) -> str:
        v = var[name]
        # Reals as C99 hex floats (strtod reads them): the script carries every bit.
        text = float(value).hex() if v.type == "Real" else str(int(value))
        return f"{prefix} {'r' if v.type == 'Real' else 'i'} {v.valueReference} {text}"

    lines = [line("param", k, v) for k, v in params.items()]
    for step, inputs in plan:
        expanded = HumanFMU._expand(inputs)
        lines += [line(f"at {round(step * 0.01 / h)}", k, v) for k, v in expanded.items()]
    for name in outputs:
        v = var[name]
        lines.append(f"out {'r' if v.type == 'Real' else 'i'} {v.valueReference}")
    lines += [f"reload {k}" for k in reload_at]
    lines.append(f"{clock} {float(h).hex()} {n}")
    return "\n".join(lines) + "\n"


def _run_master(master: Path, fmu: Path, tmp_path: Path, script: str) -> np.ndarray:
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzipped)
    md = read_model_description(str(fmu))
    (tmp_path / "script.txt").write_text(script)
    lib = unzipped / "binaries" / "linux64" / "human_motion.so"
    res = subprocess.run(
        [str(master), str(lib), md.guid, (unzipped / "resources").as_uri(), str(tmp_path / "script.txt")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    return np.loadtxt(res.stdout.splitlines()[1:], delimiter=",")


@pytest.mark.parametrize(
    "params",
    [{}, {"handedness": 1, "reach_model": 1, "stature": 1.62, "stance_y": 0.1, "speed_sigma": 0.25, "seed": 17}],
)
def test_second_importer_agrees_with_fmpy(master: Path, fmu: Path, tmp_path: Path, params: dict) -> None:
    """tests/fmus/fmi2_master.c (dlopen, no FMPy) and the FMPy-based adapter give the same outputs, body
    included, to 1e-12; the master also serialises the state into a fresh instance half-way."""
    md = read_model_description(str(fmu))
    h, n = 0.02, 2500
    outputs = [*HumanOutputs._fields, *Posture._fields, *BODY_OUTPUT_NAMES]
    got = _run_master(master, fmu, tmp_path, _script(md, params, PLAN, h, n, outputs, reload_at=[1234]))
    assert got.shape == (n + 1, 1 + len(outputs))
    at = {round(k * 0.01 / h): inputs for k, inputs in PLAN}
    rows = []
    with HumanFMU(fmu, "ref", params) as human:
        rows.append([0.0, *human.get(*outputs)])
        for k in range(n):
            if k in at:
                human.set_inputs(**at[k])
            human.do_step(k * h, h)
            rows.append([(k + 1) * h, *human.outputs(), *human.posture(), *human.body().ravel(), *human.body_speeds()])
    want = np.array(rows, dtype=float)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_second_importer_agrees_with_simulate_fmu(master: Path, fmu: Path, tmp_path: Path) -> None:
    md = read_model_description(str(fmu))
    start = {"target_x": 0.3, "target_y": 0.7, "target_z": 0.05, "command": 1, "work_time": 2.0, "stature": 1.8}
    outputs = ["hand_x", "lean", "reachable", *BODY_OUTPUT_NAMES]
    h, n = 0.05, 400
    got = _run_master(master, fmu, tmp_path, _script(md, start, [], h, n, outputs, reload_at=[], clock="grid"))
    r = simulate_fmu(str(fmu), stop_time=n * h, step_size=h, output_interval=h, start_values=start, output=outputs)
    assert len(r) == n + 1
    want = np.column_stack([r["time"], *(r[name] for name in outputs)]).astype(float)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert got[:, 2].max() > 0.3  # it leaned


# --------------------------------------------------------------------------- random use


body_params = st.fixed_dictionaries(
    {
        "stature": st.floats(1.40, 2.10),
        "handedness": st.integers(0, 1),
        "reach_model": st.integers(0, 1),
        "facing": st.floats(-math.pi, math.pi),
        "stance_x": st.floats(-0.5, 1.5),
        "stance_y": st.floats(-1.0, 1.0),
        "max_lean": st.floats(0.0, 1.2),
        "max_step": st.floats(0.0, 1.0),
        "seed": st.integers(0, 1000),
    }
)
action = st.fixed_dictionaries(
    {
        "h": st.floats(1e-3, 3.0),
        "command": st.integers(0, 3),
        "target": st.tuples(st.floats(-0.4, 1.4), st.floats(-1.0, 1.0), st.floats(-0.1, 1.1)),
        "work_time": st.floats(0.0, 3.0),
    }
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params=body_params, actions=st.lists(action, min_size=1, max_size=25))
def test_random_use_keeps_the_body_whole(params: dict, actions: list[dict]) -> None:
    with HumanFMU(fmu_path(), "prop", params) as human:
        want = _expected_lengths(human.anthropometry(), params["stature"])
        k = "left_hand" if params["handedness"] else "right_hand"
        times = [0.0]
        for a in actions:
            h = a.pop("h")
            human.set_inputs(**a)
            human.do_step(math.fsum(times), h)
            times.append(h)
            body, p, out = human.body(), human.posture(), human.outputs()
            assert np.all(np.isfinite(body))
            for name, value in _lengths(body).items():
                assert abs(value - want[name]) < 1e-9, name
            assert 0.0 <= p.lean <= params["max_lean"] + 1e-12
            offset = np.hypot(p.stance_now_x - params["stance_x"], p.stance_now_y - params["stance_y"])
            assert offset <= params["max_step"] + 1e-12
            assert p.reach_deficit >= 0.0
            if p.reachable:
                assert np.array_equal(body[P[k], :3], out.hand)
            assert body[P["pelvis"], 2] == pytest.approx(FLOOR + 0.530 * params["stature"], abs=1e-12)


def test_readme_documents_every_variable(fmu: Path) -> None:
    """fmus/README.md names every variable of modelDescription.xml (body points by their point name)."""
    readme = (Path(__file__).resolve().parents[2] / "fmus" / "README.md").read_text(encoding="utf-8")
    md = read_model_description(str(fmu))
    body = set(BODY_OUTPUT_NAMES)
    for v in md.modelVariables:
        if v.name not in body:
            assert f"`{v.name}`" in readme, v.name
    for point in BODY_POINTS:
        assert f"`{point}`" in readme, point
    assert "200 + 6k" in readme and "272 + k" in readme


def test_hand_straight_below_the_shoulder(fmu: Path) -> None:
    """The swivel's reference (world down) is along the arm: the trunk's backward axis takes its place."""
    with HumanFMU(fmu, "below") as human:
        a = human.anthropometry()
        shoulder = np.array([1.15, 0.5 * a["shoulder_width"], FLOOR + a["shoulder_height"]])  # upright, facing -x
        target = (float(shoulder[0]), float(shoulder[1]), 0.2)
        human.set_inputs(target=target, command=3)
        human.do_step(0.0, 60.0)
        body, posture = human.body(), human.posture()
        assert posture.lean == 0.0 and posture.twist == 0.0
        np.testing.assert_allclose(body[P["right_shoulder"], :3], shoulder, atol=1e-15)
        assert posture.reachable and np.array_equal(body[P["right_hand"], :3], target)
        elbow = body[P["right_elbow"], :3]
        # Behind (facing -x, back is +x), swivelled the full 20 deg outward (+y, the right).
        assert elbow[0] > shoulder[0] + 0.05
        assert math.degrees(math.atan2(elbow[1] - shoulder[1], elbow[0] - shoulder[0])) == pytest.approx(20.0)
        first = body
        human.set_inputs(target=(0.5, 0.0, 0.1))
        human.do_step(60.0, 60.0)
        human.set_inputs(target=target)
        human.do_step(120.0, 60.0)
        assert np.array_equal(human.body(), first)
