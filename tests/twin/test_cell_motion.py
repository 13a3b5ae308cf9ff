"""Ruckig motion: seeded random moves within UR5 limits, TCP speed cap, speed override."""

from __future__ import annotations

import numpy as np
import pytest

from twin.core.cell.kinematics import Kinematics
from twin.core.cell.motion import UR5_LIMITS, JointMotion, MotionSample

V = np.array(UR5_LIMITS.velocity)
A = np.array(UR5_LIMITS.acceleration)
J = np.array(UR5_LIMITS.jerk)
DT = 0.002


@pytest.fixture(scope="module")
def kin():
    return Kinematics()


def _poses(kin: Kinematics, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out, q = [], kin.home.copy()
    while len(out) < n:
        target = [rng.uniform(0.25, 0.65), rng.uniform(-0.35, 0.35), rng.uniform(0.05, 0.35)]
        r = kin.solve_down(target, q, seed=seed)
        if r.ok:
            out.append(r.q)
            q = r.q
    return out


def _run(motion: JointMotion, override, max_steps: int = 200_000) -> list[MotionSample]:
    samples = []
    for n in range(max_steps):
        s = motion.update(override(n))
        samples.append(s)
        if s.finished:
            return samples
    raise AssertionError("move did not finish")


def _check_limits(samples: list[MotionSample], q0: np.ndarray) -> None:
    q = np.array([q0] + [s.q for s in samples])
    qd = np.array([np.zeros(6)] + [s.qd for s in samples])
    qdd = np.array([np.zeros(6)] + [s.qdd for s in samples])
    tol = 1e-6
    assert np.all(np.abs(qd) <= V * (1 + tol))
    assert np.all(np.abs(qdd) <= A * (1 + tol))
    # Mean-value bounds between cycles: no jump in position, velocity or acceleration.
    assert np.all(np.abs(np.diff(q, axis=0)) <= V * DT * (1 + tol) + 1e-12)
    assert np.all(np.abs(np.diff(qd, axis=0)) <= A * DT * (1 + tol) + 1e-12)
    assert np.all(np.abs(np.diff(qdd, axis=0)) <= J * DT * (1 + 1e-3) + 1e-9)


def _random_override(seed: int):
    rng = np.random.default_rng(seed)
    levels = rng.choice([0.0, 0.2, 0.6, 1.0], size=1000)
    return lambda n: float(levels[(n // 150) % len(levels)])


@pytest.mark.parametrize("ee_speed", [0.05, None])
def test_random_joint_moves_respect_limits_and_the_tcp_cap(kin, ee_speed):
    poses = _poses(kin, 8, seed=5)
    motion = JointMotion(kin, poses[0], ee_speed=ee_speed)
    for i, (a, b) in enumerate(zip(poses, poses[1:], strict=False)):
        assert motion.plan(b).ok
        samples = _run(motion, _random_override(i) if i % 2 else (lambda n: 1.0))
        _check_limits(samples, a)
        assert np.array_equal(samples[-1].q, b)
        # Phase synchronization: the joint path is the straight segment a -> b.
        u = (b - a) / np.linalg.norm(b - a)
        for s in samples[:: max(len(samples) // 50, 1)]:
            off = (s.q - a) - ((s.q - a) @ u) * u
            assert np.linalg.norm(off) < 1e-9
        if ee_speed is not None:
            speed = max(np.linalg.norm(kin.tcp_velocity(s.q, s.qd)) for s in samples)
            assert speed <= ee_speed * (1 + 1e-3)
            assert speed > 0.5 * ee_speed  # the cap is used, not just respected


def test_straight_line_moves_respect_limits_and_the_tcp_cap(kin):
    start = kin.solve_down([0.5, 0.1, 0.25], kin.home).q
    status, line = kin.line(start, np.array([0.5, 0.1, 0.02]))
    assert status == "ok"
    motion = JointMotion(kin, start, ee_speed=0.05)
    for path, override in ((line, lambda n: 1.0), (line[::-1], _random_override(3))):
        assert motion.plan_path(path).ok
        samples = _run(motion, override)
        _check_limits(samples, path[0])
        pts = np.array([kin.tcp_position(s.q) for s in samples])
        assert np.max(np.linalg.norm(pts[:, :2] - [0.5, 0.1], axis=1)) < 2e-4
        speed = max(np.linalg.norm(kin.tcp_velocity(s.q, s.qd)) for s in samples)
        assert 0.04 < speed <= 0.05 * (1 + 2e-3)


def test_path_must_start_where_the_arm_rests(kin):
    motion = JointMotion(kin, kin.home)
    result = motion.plan_path(np.array([kin.home + 0.1, kin.home + 0.2]))
    assert result.status == "error" and "start" in result.message


def test_override_slows_stops_and_resumes_without_a_jump(kin):
    a, b = _poses(kin, 2, seed=9)
    reference = JointMotion(kin, a, ee_speed=0.05)
    reference.plan(b)
    free = _run(reference, lambda n: 1.0)

    motion = JointMotion(kin, a, ee_speed=0.05)
    motion.plan(b)
    stop_at, resume_at = len(free) // 3, len(free) // 3 + 600

    def override(n: int) -> float:
        return 0.0 if stop_at <= n < resume_at else 1.0

    samples = _run(motion, override)
    _check_limits(samples, a)
    # Stopped: velocity reaches exactly zero and the arm stands still.
    held = samples[resume_at - 100 : resume_at]
    assert all(np.all(s.qd == 0.0) for s in held)
    assert np.all(np.ptp(np.array([s.q for s in held]), axis=0) == 0.0)
    # Resumed on the same path to the same goal, later than without the stop.
    assert np.array_equal(samples[-1].q, b)
    assert len(samples) > len(free) + 500
    stopped_q = held[-1].q
    on_path = min(np.linalg.norm(f.q - stopped_q) for f in free)
    assert on_path < 1e-4
    # An unfiltered stop would drop this velocity in one cycle: far above A * DT, so the
    # limit check above is what proves the stop smooth.
    assert np.max(np.abs(free[stop_at].qd) / (A * DT)) > 2.0


def test_a_new_move_is_refused_while_one_runs(kin):
    a, b = _poses(kin, 2, seed=2)
    motion = JointMotion(kin, a)
    assert motion.plan(b).ok
    motion.update()
    assert motion.plan(a).status == "error"


def test_override_limits_that_break_the_jerk_budget_are_refused(kin):
    from twin.core.cell.motion import OverrideLimits

    with pytest.raises(ValueError):
        JointMotion(kin, kin.home, override_limits=OverrideLimits(rate=20.0, rate_change=400.0))


@pytest.mark.parametrize("path", [False, True])
def test_play_gives_the_references_of_as_many_updates(kin, path):
    """``play(k)`` (the master's batch of control cycles) and k ``update`` calls give the same references,
    also while the override ramps; it refuses a batch that could reach the end of the move."""
    q0, q1 = _poses(kin, 2, seed=11)

    def started() -> JointMotion:
        m = JointMotion(kin, q0, ee_speed=0.25)
        if path:
            assert m.plan_path(kin.line(q0, kin.tcp_position(q0) + np.array([0.0, 0.0, -0.05]))[1]).ok
        else:
            assert m.plan(q1).ok
        return m

    overrides = [1.0] * 40 + [0.3] * 60 + [0.0] * 50 + [1.0] * 10_000
    one, batch = started(), started()
    n, played = 0, 0
    while True:
        k = 5
        ref = batch.play(k, overrides[n])
        if ref is None:
            s_b = batch.update(overrides[n])
            s_o = one.update(overrides[n])
            assert np.array_equal(s_b.q, s_o.q) and np.array_equal(s_b.qdd, s_o.qdd)
            n += 1
            if s_o.finished:
                break
            continue
        played += 1
        for i in range(k):
            s_o = one.update(overrides[n])
            assert not s_o.finished
            np.testing.assert_allclose(ref[0][i], s_o.q, rtol=0, atol=1e-12)
            np.testing.assert_allclose(ref[1][i], s_o.qd, rtol=0, atol=1e-12)
            np.testing.assert_allclose(ref[2][i], s_o.qdd, rtol=0, atol=1e-9)
        n += k
    assert played > 10
    assert batch.finished and np.array_equal(batch.last.q, one.last.q)


@pytest.mark.parametrize("n", [2, 3, 4, 7, 16])
def test_the_line_spline_is_scipys_not_a_knot_cubic(n):
    """twin.core.cell.spline rebuilds scipy's CubicSpline (default not-a-knot) so the cell needs no scipy.interpolate."""
    from scipy.interpolate import CubicSpline

    from twin.core.cell.spline import not_a_knot

    rng = np.random.default_rng(n)
    x = np.linspace(0.0, 1.0, n)
    y = np.cumsum(rng.normal(0.0, 0.05, size=(n, 6)), axis=0)
    ours, ref = not_a_knot(x, y), CubicSpline(x, y, axis=0)
    np.testing.assert_allclose(ours.c, ref.c, rtol=1e-9, atol=1e-12)
    t = np.linspace(0.0, 1.0, 97)
    for k in range(4):
        np.testing.assert_allclose(ours(t, k), ref(t, k), rtol=1e-9, atol=1e-10)


def test_a_twin_process_does_not_import_scipy_interpolate():
    import subprocess
    import sys

    code = ("import sys; from twin.core.cell.motion import JointMotion; from twin.core.orchestrator import Twin; "
            "print('scipy.interpolate' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr
