"""UR5 kinematics with Pinocchio: TCP forward kinematics and tool-down IK.

The model is built from the same URDF as the MuJoCo cell
(``twin.core.cell.description.URDF``), with one extra frame ``tcp`` at the
screwdriver tip, ``TOOL_TIP_OFFSET`` along tool0's z axis; so Pinocchio and
MuJoCo compute the same tip (a test checks it to 1e-6 m).

Inverse kinematics solves for a *position with the tool axis pointing down*
(five constraints; the rotation about the tool axis is free, which a
screwdriver does not care about). It is damped least squares
``dq = J^T (J J^T + lambda^2 I)^-1 e`` with the error ``e`` = (position error,
``z_tool x z_down``) and the angular rows taken about the tool's x and y
axes only (five rows), each step clipped to 0.4 rad and the result clamped to the
joint ranges. It starts from several seeds (the current configuration,
``HOME_Q`` and seeded random draws in the working envelope) and returns the
converged solution closest to the current configuration.

Working envelope (``WORKING_RANGES``): the URDF allows +-2 pi on most joints,
which admits elbow-down and wrist-up solutions that fold the forearm into the
table or the upper arm. The solver keeps to an elbow-up, wrist-down envelope:
shoulder lift in [-pi, 0] (upper arm above the shoulder's horizontal),
elbow in [0, pi] (elbow above the shoulder-wrist line), wrist 1 in
[-3 pi/2, pi/2] (what tool-down needs given the first two), wrist 2 in
[-pi, 0] (wrist down), pan and wrist 3 in [-pi, pi].

Result codes, not exceptions (mid-run): ``ok``; ``limit`` when the target is
reachable with the URDF ranges but not inside the working envelope;
``unreachable`` otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from twin.core.cell.description import FLANGE, HOME_Q, TOOL_TIP_OFFSET, URDF, check_installed

IKStatus = Literal["ok", "unreachable", "limit"]
PI = math.pi
WORKING_RANGES = np.array(
    [
        [-PI, PI],
        [-PI, 0.0],
        [0.0, PI],
        [-1.5 * PI, 0.5 * PI],
        [-PI, 0.0],
        [-PI, PI],
    ]
)
DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True, slots=True)
class IKResult:
    """Outcome of one IK request.

    Attributes:
        status: ``ok``, ``limit`` or ``unreachable`` (see the module docstring).
        q: the joint solution (``ok``) or the best attempt (otherwise).
        position_error: residual TCP position error, metres.
        axis_error: residual angle between the tool axis and straight down, radians.
        iterations: iterations of the winning start.
    """

    status: IKStatus
    q: np.ndarray
    position_error: float
    axis_error: float
    iterations: int

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class Kinematics:
    """Pinocchio model of the UR5 and its screwdriver.

    Args:
        base: world position of the robot base (``CellSpec.robot_base``).
        ranges: joint ranges the solver keeps to (default ``WORKING_RANGES``).
    """

    def __init__(self, base: tuple[float, float, float] = (0.0, 0.0, 0.0), ranges: np.ndarray | None = None):
        check_installed()
        self.model = pin.buildModelFromUrdf(str(URDF))
        flange = self.model.getFrameId(FLANGE)
        parent = self.model.frames[flange]
        placement = parent.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, TOOL_TIP_OFFSET]))
        self.tcp_frame = self.model.addFrame(pin.Frame("tcp", parent.parentJoint, flange, placement, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self.base = np.asarray(base, dtype=float)
        self.urdf_ranges = np.stack([self.model.lowerPositionLimit, self.model.upperPositionLimit], axis=1)
        r = WORKING_RANGES if ranges is None else np.asarray(ranges, dtype=float)
        self.ranges = np.stack([np.maximum(r[:, 0], self.urdf_ranges[:, 0]), np.minimum(r[:, 1], self.urdf_ranges[:, 1])], axis=1)
        self.velocity_limits = self.model.velocityLimit.copy()
        self.home = np.array(HOME_Q)

    # --- forward --------------------------------------------------------------------

    def tcp_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of the tool tip."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        m = self.data.oMf[self.tcp_frame]
        return m.translation + self.base, m.rotation.copy()

    def tcp_position(self, q: np.ndarray) -> np.ndarray:
        return self.tcp_pose(q)[0]

    def capsules(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The robot's bounding capsules (``twin.core.cell.proximity.robot_capsules``) in the world at each of the
        joint configurations ``qs`` (K, 6): ends ``a``, ``b`` (K, 9, 3) and radii (9,)."""
        from twin.core.cell.proximity import robot_capsules

        caps = robot_capsules()
        if not hasattr(self, "_cap_frames"):
            self._cap_frames = [self.model.getFrameId("tool0" if c.body == "screwdriver" else c.body) for c in caps]
            self._cap_a = np.array([c.a for c in caps])
            self._cap_b = np.array([c.b for c in caps])
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        a = np.empty((len(qs), len(caps), 3))
        b = np.empty_like(a)
        for k, q in enumerate(qs):
            pin.framesForwardKinematics(self.model, self.data, q)
            for j, f in enumerate(self._cap_frames):
                m = self.data.oMf[f]
                a[k, j] = m.rotation @ self._cap_a[j] + m.translation + self.base
                b[k, j] = m.rotation @ self._cap_b[j] + m.translation + self.base
        return a, b, np.array([c.radius for c in caps])

    def tcp_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x6 Jacobian of the tip (linear rows first), world-aligned axes."""
        # One pass for the tip alone; it also leaves the tip's placement in data.oMf (the IK reads it).
        return pin.computeFrameJacobian(self.model, self.data, np.asarray(q, dtype=float), self.tcp_frame,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    def tcp_velocity(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """World linear velocity of the tip."""
        return self.tcp_jacobian(q)[:3] @ np.asarray(qd, dtype=float)

    # --- inverse --------------------------------------------------------------------

    def _solve(
        self, target: np.ndarray, q0: np.ndarray, ranges: np.ndarray, tol: float, max_iter: int, damping: float
    ) -> tuple[np.ndarray, float, float, int, bool]:
        q = np.clip(q0, ranges[:, 0], ranges[:, 1])
        damp = damping**2 * np.eye(5)
        jj = np.empty((5, 6))
        e = np.empty(5)
        ep = ea = checkpoint = math.inf
        for it in range(1, max_iter + 1):
            jac = self.tcp_jacobian(q)
            m = self.data.oMf[self.tcp_frame]
            rot = m.rotation
            z = rot[:, 2]
            e_pos = target - (m.translation + self.base)
            # z x (0, 0, -1): the rotation that turns the tool axis straight down.
            e_rot = np.array([-z[1], z[0], 0.0])
            ep = math.sqrt(float(e_pos @ e_pos))
            ea = math.atan2(math.hypot(z[0], z[1]), -z[2])
            if ep < tol and ea < tol:
                return q, ep, ea, it, True
            # A start that has not halved its error in 10 iterations is stuck (on a limit).
            if it % 10 == 0:
                if ep + ea > 0.5 * checkpoint:
                    return q, ep, ea, it, False
                checkpoint = ep + ea
            # Angular rows about the tool's x and y axes only: rotation about its axis is free.
            xy = rot[:, :2].T
            jj[:3] = jac[:3]
            jj[3:] = xy @ jac[3:]
            e[:3] = e_pos
            e[3:] = xy @ e_rot
            dq = jj.T @ np.linalg.solve(jj @ jj.T + damp, e)
            step = float(np.max(np.abs(dq)))
            if step > 0.4:
                dq *= 0.4 / step
            q = np.minimum(np.maximum(q + dq, ranges[:, 0]), ranges[:, 1])
        return q, ep, ea, max_iter, False

    def solve_down(
        self,
        target: np.ndarray,
        q_current: np.ndarray | None = None,
        *,
        seed: int = 0,
        starts: int = 6,
        tol: float = 1e-6,
        max_iter: int = 60,
        damping: float = 1e-3,
    ) -> IKResult:
        """IK for the tip at ``target`` (world) with the tool axis straight down.

        Args:
            target: world position of the tip.
            q_current: configuration to stay close to (default ``HOME_Q``).
            seed: seed of the random starts (same seed, same answer).
            starts: number of starts (current, home, then random).
            tol: convergence tolerance (metres and radians).
            max_iter: iterations per start.
            damping: DLS damping lambda.
        """
        target = np.asarray(target, dtype=float)
        qc = self.home if q_current is None else np.asarray(q_current, dtype=float)
        rng = np.random.default_rng(seed)
        seeds = [qc, self.home]
        if starts > 2:
            seeds += list(rng.uniform(self.ranges[:, 0], self.ranges[:, 1], size=(starts - 2, 6)))
        best: tuple[float, np.ndarray, float, float, int] | None = None
        fallback: tuple[float, np.ndarray, float, float, int] | None = None
        for s in seeds[:max(starts, 1)]:
            q, ep, ea, it, ok = self._solve(target, s, self.ranges, tol, max_iter, damping)
            if ok:
                dist = float(np.linalg.norm(q - qc))
                if best is None or dist < best[0]:
                    best = (dist, q, ep, ea, it)
            elif fallback is None or ep + ea < fallback[0]:
                fallback = (ep + ea, q, ep, ea, it)
        if best is not None:
            _, q, ep, ea, it = best
            return IKResult("ok", q, ep, ea, it)
        assert fallback is not None
        _, q, ep, ea, it = fallback
        # Reachable at all?  Try again with the URDF's full ranges.
        for s in seeds[:max(starts, 1)]:
            q2, ep2, ea2, it2, ok = self._solve(target, s, self.urdf_ranges, tol, max_iter, damping)
            if ok:
                return IKResult("limit", q2, ep2, ea2, it2)
        return IKResult("unreachable", q, ep, ea, it)

    def approach(
        self, point: np.ndarray, q_current: np.ndarray | None = None, *, height: float = 0.10, seed: int = 0
    ) -> IKResult:
        """IK for the approach pose ``height`` metres above ``point``, tool down."""
        return self.solve_down(np.asarray(point, dtype=float) + np.array([0.0, 0.0, height]), q_current, seed=seed)

    def line(
        self, q_start: np.ndarray, end: np.ndarray, *, spacing: float = 0.01, tol: float = 1e-7
    ) -> tuple[IKStatus, np.ndarray]:
        """Joint samples of a straight tool-down line from ``fk(q_start)`` to ``end``.

        The points are equally spaced (at most ``spacing`` apart); each is solved
        from the previous solution only, so the samples form one continuous
        branch. Returns the first failing status (and the samples so far) or
        ``("ok", samples)`` with ``samples[0] = q_start``.
        """
        q = np.asarray(q_start, dtype=float)
        start = self.tcp_position(q)
        end = np.asarray(end, dtype=float)
        n = max(int(np.ceil(np.linalg.norm(end - start) / spacing)), 2)
        out = [q]
        for i in range(1, n + 1):
            r = self.solve_down(start + (end - start) * (i / n), out[-1], starts=1, tol=tol)
            if not r.ok:
                return r.status, np.array(out)
            out.append(r.q)
        return "ok", np.array(out)

    def within_ranges(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= self.ranges[:, 0] - tol) and np.all(q <= self.ranges[:, 1] + tol))
