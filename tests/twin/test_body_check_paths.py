"""The executed step's shortcuts give what the plain computation gives, bit for bit: the whole-body measurement
with its coherent bounds and its unchanged-body reuse against a fresh Proximity that asks every pair, the cell's
row-wise play against one set_joint_targets and one physics step per row, and the arm's lag and rest against
numpy's own figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.core import body as bodymod
from twin.core.cell.kinematics import Kinematics
from twin.core.cell.proximity import Proximity
from twin.core.cell.scene import Cell
from twin.core.scenario import load


def _plain(cell: Cell, radii: np.ndarray) -> Proximity:
    """A Proximity with nothing remembered: measure() without joint positions asks every pair exactly."""
    p = cell.proximity
    fresh = Proximity(cell.model, cell.data, p.hg, p.hm, p.hand_geom, p.hand_mocap, p.rg)
    fresh.set_radii(radii)
    return fresh


def _same(got, want) -> None:
    (cl, hc), (cl0, hc0) = got, want
    assert (cl.distance, cl.human_part, cl.robot_link, cl.s) == (cl0.distance, cl0.human_part, cl0.robot_link, cl0.s)
    assert cl.p_human.tobytes() == cl0.p_human.tobytes() and cl.p_robot.tobytes() == cl0.p_robot.tobytes()
    assert (hc.distance, hc.robot_link, hc.p_robot.tobytes()) == (hc0.distance, hc0.robot_link, hc0.p_robot.tobytes())


def _start_body(rng, centre) -> np.ndarray:
    """Twelve points around ``centre`` in an adult's proportions, in a random pose, velocities zero."""
    b = np.zeros((12, 6))
    pelvis = centre + rng.uniform(-0.1, 0.1, 3)
    up = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 1.0])
    up /= np.linalg.norm(up)
    b[0, :3], b[1, :3], b[2, :3] = pelvis, pelvis + 0.33 * up, pelvis + 0.50 * up
    b[3, :3] = b[2, :3] + 0.2 * up
    side = np.cross(up, rng.normal(size=3))
    side /= np.linalg.norm(side)
    b[4, :3], b[5, :3] = b[2, :3] + 0.227 * side, b[2, :3] - 0.227 * side
    for chain in ((4, 6, 8, 10), (5, 7, 9, 11)):
        for prev, idx, length in zip(chain[:-1], chain[1:], (0.33, 0.26, 0.19), strict=True):
            u = rng.normal(size=3)
            b[idx, :3] = b[prev, :3] + length * u / np.linalg.norm(u)
    return b


@pytest.mark.parametrize("scenario", ["toybox", "hdd"])
def test_the_coherent_and_reused_measurement_is_the_plain_one(scenario) -> None:
    """Along a random walk of the arm and the body (the body held for some steps, as the FMU holds it between
    its steps; held as the same array, as an equal copy, and changed in place), the long-lived Proximity (coherent
    bounds, what an unchanged body gives kept) answers exactly what a fresh one asking every pair answers; and it
    asks fewer pairs."""
    sc = load(scenario)
    cell = Cell(sc.product)
    kin = Kinematics(sc.product.cell.robot_base)
    radii = bodymod.radii(1.75)
    prox = cell.proximity
    prox.set_radii(radii)
    rng = np.random.default_rng(3)
    lo, hi = kin.ranges[:, 0], kin.ranges[:, 1]
    q = cell.joint_positions()
    base = sc.product.cell.robot_base
    body = _start_body(rng, np.array([base[0] + 0.55, base[1], base[2] - 0.6]))
    asked_plain = 0
    close = 0
    for step in range(160):
        if step % 40 == 0:  # now and then a jump: far moves and near ones
            q = rng.uniform(lo, hi)
        else:
            q = np.clip(q + rng.normal(0.0, 0.01, 6), lo, hi)  # a 10 ms step at up to about 1 rad/s
        cell.set_joint_positions(q)
        kind = step % 5
        if kind == 0:
            body = body.copy()
            body[:, :3] += rng.normal(0.0, 0.02, (12, 3))
        elif kind == 1:
            body = body.copy()  # equal bytes, another array
        elif kind == 2:
            body[rng.integers(12), :3] += rng.normal(0.0, 0.05, 3)  # changed in place: the same array, moved
        # kind 3, 4: the very same array again
        hand = tuple(float(x) for x in body[11, :3])
        prox.set_body(body, hand)
        got = prox.measure(cell.joint_positions(), cell.joint_lag())
        plain = _plain(cell, radii)
        plain.set_body(body, hand)
        want = plain.measure()
        _same(got, want)
        asked_plain += plain.queries
        close += got[0].distance < 0.3
    assert prox.queries < asked_plain / 3
    assert close > 10  # the walk came near the arm, where the bounds have to work


def test_a_still_body_leaves_the_odometers_where_they_were() -> None:
    """A body of the same bytes moved by nothing: the body odometers do not move; the arm's is the sum of
    |dq| (numpy's) plus both lags, times the lever."""
    sc = load("toybox")
    cell = Cell(sc.product)
    prox = cell.proximity
    prox.set_radii(bodymod.radii(1.75))
    rng = np.random.default_rng(5)
    body = _start_body(rng, np.array([0.6, 0.0, 0.3]))
    hand = tuple(body[11, :3].tolist())
    q1 = cell.joint_positions()
    prox.set_body(body, hand)
    prox.measure(q1, 1e-4)
    odo = prox._odo_h.copy()
    q2 = q1 + rng.normal(0.0, 1e-3, 6)
    cell.set_joint_positions(q2)
    prox.set_body(body.copy(), hand)
    prox.measure(cell.joint_positions(), 2e-4)
    assert prox._odo_h.tobytes() == odo.tobytes()
    q2 = cell.joint_positions()
    assert prox._odo_r == (float(np.abs(q2 - q1).sum()) + 2e-4 + 1e-4) * Proximity.ROBOT_LEVER
    moved = body.copy()
    moved[3, :3] += 0.01
    prox.set_body(moved, hand)
    prox.measure(cell.joint_positions(), 0.0)
    assert prox._odo_h[bodymod.CAPSULE_INDEX["head"]] > odo[bodymod.CAPSULE_INDEX["head"]]


def test_cell_play_is_one_set_joint_targets_and_one_step_per_row() -> None:
    """Cell.play on (k, 6) references (C-ordered, and the strided views JointMotion.play hands it) leaves the
    physics exactly where k rounds of set_joint_targets and step leave it."""
    sc = load("toybox")
    rows, each = Cell(sc.product), Cell(sc.product)
    assert rows._play_rows  # the cell as built takes the row-wise path
    rng = np.random.default_rng(9)
    q = rows.joint_positions()
    for k in (1, 5, 12):
        prof = np.empty((k, 3, 6))  # as JointMotion.play reads Ruckig: q, qd, qdd as strided views
        prof[:, 0] = q + np.cumsum(rng.normal(0.0, 1e-3, (k, 6)), axis=0)
        prof[:, 1] = rng.normal(0.0, 0.1, (k, 6))
        prof[:, 2] = rng.normal(0.0, 1.0, (k, 6))
        for ref in ((prof[:, 0], prof[:, 1], prof[:, 2]), tuple(np.ascontiguousarray(prof[:, i]) for i in range(3))):
            rows.play(*ref)
            for i in range(k):
                each.set_joint_targets(ref[0][i], ref[1][i], ref[2][i])
                each.step(1)
            assert rows.steps == each.steps
            for name in ("qpos", "qvel", "ctrl", "qfrc_applied", "qacc"):
                assert getattr(rows.data, name).tobytes() == getattr(each.data, name).tobytes(), name
        q = prof[-1, 0]


def test_joint_lag_and_rest_are_numpys_figures() -> None:
    cell = Cell(load("toybox").product)
    rng = np.random.default_rng(2)
    dof = cell._ix_dof
    rest = cell.REST_SPEED
    cases = [rng.normal(0.0, 10.0 ** rng.uniform(-9, 0), 6) for _ in range(300)]
    cases += [np.full(6, rest), np.full(6, -rest), np.zeros(6), np.array([0, 0, math.nan, 0, 0, 0.0]),
              np.array([rest * 0.999, -rest * 0.999, 0, 0, 0, 0]), np.array([0, 0, 0, 0, 0, -rest])]
    for v in cases:
        cell.data.qvel[dof] = v
        qv = cell.data.qvel[dof]
        lag, want = cell.joint_lag(), float(np.abs(qv).sum()) * cell.timestep
        assert lag == want or (math.isnan(lag) and math.isnan(want))
        assert cell.at_rest() == bool(qv.max() < rest and -qv.min() < rest)
    assert np.array_equal(cell.joint_positions(), cell.data.qpos[cell._qadr])
