"""Jerk-limited joint motion with Ruckig, a TCP speed cap and a safety override.

A move is a rest-to-rest joint-space trajectory computed once by Ruckig
(``calculate``, phase synchronization, so the path is the straight joint-space
segment ``q0 + sigma (q1 - q0)``), then played online, one ``update()`` per
2 ms control cycle, on a *trajectory clock* ``s`` that runs at the filtered
speed override ``r`` in [0, 1]: ``ds/dt = r``. ``r`` itself comes from a
one-DoF Ruckig in velocity control (``ControlInterface.Velocity``) whose
position is ``s``, velocity ``r``, acceleration ``r'`` and jerk ``r''``, so a
step in the override from the safety monitor becomes a jerk-limited change of
speed: the robot slows, stops (``r = 0`` freezes ``s``) and resumes on the same
geometric path, with continuous position, velocity and acceleration.

With time scaling the commanded joint derivatives are::

    qd   = q'(s) r
    qdd  = q''(s) r^2 + q'(s) r'
    qddd = q'''(s) r^3 + 3 q''(s) r r' + q'(s) r''

so the planned trajectory keeps headroom for the override terms. With the
override limits ``rho1 = max |r'|`` and ``rho2 = max |r''|`` each joint is
planned with ``v_p <= min(V, A / (2 rho1))``, ``a_p = A - v_p rho1`` and
``j_p = J - 3 a_p rho1 - v_p rho2``; then ``|qdd| <= A`` and ``|qddd| <= J``
for every override history (``r <= 1``).

UR5 limits (``UR5_LIMITS``):

* velocity 3.15 rad/s (shoulders, elbow) and 3.2 rad/s (wrists): the URDF's
  ``<limit velocity=...>`` of ``ur5_robot.urdf``;
* acceleration 5 rad/s^2 on every joint: the value the Universal Robots MoveIt
  configurations use for time parametrization (the robot itself limits torque,
  not acceleration);
* jerk 50 rad/s^3 on every joint: no published figure; chosen ten times the
  acceleration limit per second, smooth enough for a 2 ms servo.

Straight Cartesian moves (``plan_path``, used to descend onto a screw and to
retract) follow joint samples of the line (``Kinematics.line``) through a
cubic spline ``q(sigma)``; a one-DoF Ruckig profile ``sigma(s)`` (rest to rest,
0 to 1) is limited so that every joint keeps the same ``v_p, a_p, j_p`` as
above: with ``D_k = max |d^k q / d sigma^k|`` per joint,
``sigma_dot <= v_p / D_1``, ``sigma_ddot <= (a_p - D_2 sigma_dot^2) / D_1`` and
``sigma_dddot <= (j_p - D_3 sigma_dot^3 - 3 D_2 sigma_dot sigma_ddot) / D_1``.

TCP speed cap (001 Table 6: 0.05 m/s; ``CellSpec.ee_speed``): along the
straight joint path the tip speed is ``|J_v(q(sigma)) dq| sigma_dot``; the
planner samples ``L = max_sigma |J_v dq|`` and scales every joint's velocity
limit to ``|dq_j| * 0.95 cap / L``, so the phase-synchronized profile never
moves the tip faster than the cap (a test samples it densely).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, Synchronization, Trajectory

from twin.core.cell.kinematics import Kinematics
from twin.core.cell.spline import CubicPiecewise, not_a_knot

CONTROL_CYCLE = 0.002


@dataclass(frozen=True, slots=True)
class JointLimits:
    """Per-joint kinematic limits (rad/s, rad/s^2, rad/s^3)."""

    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    jerk: tuple[float, ...]


UR5_LIMITS = JointLimits(
    velocity=(3.15, 3.15, 3.15, 3.2, 3.2, 3.2),
    acceleration=(5.0,) * 6,
    jerk=(50.0,) * 6,
)


@dataclass(frozen=True, slots=True)
class OverrideLimits:
    """How fast the speed override may change: ``|r'| <= rate``, ``|r''| <= rate_change``.

    The defaults stop from full speed in about 0.6 s.
    """

    rate: float = 2.0
    rate_change: float = 20.0


@dataclass(frozen=True, slots=True)
class MotionSample:
    """One control cycle's reference."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    s: float
    override: float
    finished: bool


@dataclass(frozen=True, slots=True)
class PlanResult:
    status: Literal["ok", "error"]
    duration: float = 0.0
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class JointMotion:
    """Plays jerk-limited joint moves online under a speed override.

    Args:
        kin: kinematics for the TCP speed cap.
        q0: the configuration the arm rests in now.
        limits: joint limits (default ``UR5_LIMITS``).
        ee_speed: TCP speed cap in m/s (``CellSpec.ee_speed``); ``None`` for none.
        dt: control cycle in seconds.
        override_limits: how fast the override may change.
        cap_samples: path samples for the TCP speed bound.
    """

    def __init__(
        self,
        kin: Kinematics,
        q0: np.ndarray,
        *,
        limits: JointLimits = UR5_LIMITS,
        ee_speed: float | None = 0.05,
        dt: float = CONTROL_CYCLE,
        override_limits: OverrideLimits = OverrideLimits(),
        cap_samples: int = 64,
    ):
        self.kin = kin
        self.dt = dt
        self.limits = limits
        self.ee_speed = ee_speed
        self.cap_samples = cap_samples
        self.override_limits = override_limits
        v, a, j = (np.asarray(x, dtype=float) for x in (limits.velocity, limits.acceleration, limits.jerk))
        rho1, rho2 = override_limits.rate, override_limits.rate_change
        self._v_max = np.minimum(v, a / (2.0 * rho1))
        worst_j = j - 3.0 * (a - self._v_max * rho1) * rho1 - self._v_max * rho2
        if np.any(worst_j <= 0):
            raise ValueError("override limits too fast for the joint jerk limits: lower rate or rate_change")
        self._v, self._a, self._j = v, a, j
        self._otg = Ruckig(6)
        self._traj = Trajectory(6)
        self._otg1 = Ruckig(1)
        self._traj1 = Trajectory(1)
        self._spline: CubicPiecewise | None = None
        self._duration = 0.0
        self._q_goal = np.asarray(q0, dtype=float).copy()
        self._q_start = self._q_goal.copy()
        self._planned = False
        # Trajectory clock: a 1-DoF Ruckig in velocity control, position s, velocity r.
        self._clock = Ruckig(1, dt)
        self._clock_in = InputParameter(1)
        self._clock_out = OutputParameter(1)
        self._clock_calc: tuple[float, float, float, float] | None = None  # the input of the clock's last plan
        self._clock_in.control_interface = ControlInterface.Velocity
        self._clock_in.current_position = [0.0]
        self._clock_in.current_velocity = [1.0]
        self._clock_in.current_acceleration = [0.0]
        self._clock_in.max_velocity = [1.0]
        self._clock_in.max_acceleration = [rho1]
        self._clock_in.max_jerk = [rho2]
        self._clock_in.target_velocity = [1.0]
        self._clock_in.target_acceleration = [0.0]
        self._s = 0.0
        self._last = MotionSample(self._q_goal.copy(), np.zeros(6), np.zeros(6), 0.0, 1.0, True)
        self._speed_of: MotionSample | None = None
        self._speed = 0.0

    # --- planning -------------------------------------------------------------------

    @property
    def duration(self) -> float:
        """Duration of the current move at override 1."""
        return self._duration

    @property
    def finished(self) -> bool:
        return self._last.finished

    @property
    def last(self) -> MotionSample:
        return self._last

    def holding(self, override: float = 1.0) -> bool:
        """The arm rests at its goal and the trajectory clock already runs at ``override``: ``update``
        would return the same sample and leave every state as it is (an event-driven master may skip it)."""
        target = float(min(max(override, 0.0), 1.0))
        return ((not self._planned or self._last.finished) and self._clock_in.current_velocity[0] == target
                and self._clock_in.current_acceleration[0] == 0.0)

    def tcp_speed(self) -> float:
        """Commanded TCP speed of the last sample, m/s (for the safety monitor)."""
        last = self._last
        if self._speed_of is not last:  # asked several times per macro step, computed once per sample
            v = self.kin.tcp_velocity(last.q, last.qd)
            self._speed = math.sqrt(float(v @ v))
            self._speed_of = last
        return self._speed

    def path_speed_bound(self, q_from: np.ndarray, q_to: np.ndarray) -> float:
        """``max_sigma |J_v(q(sigma)) (q_to - q_from)|``: TCP speed per unit path rate."""
        dq = q_to - q_from
        peak = 0.0
        for sigma in np.linspace(0.0, 1.0, self.cap_samples):
            peak = max(peak, float(np.linalg.norm(self.kin.tcp_jacobian(q_from + sigma * dq)[:3] @ dq)))
        return peak

    def plan(self, q_to: np.ndarray) -> PlanResult:
        """Start a move from where the last one ended (at rest) to ``q_to``."""
        if not self._last.finished:
            return PlanResult("error", message="a move is still running")
        q_from = self._q_goal.copy()
        q_to = np.asarray(q_to, dtype=float)
        dq = q_to - q_from
        v_p = self._v_max.copy()
        if self.ee_speed is not None:
            bound = self.path_speed_bound(q_from, q_to)
            if bound > 1e-12:
                sigma_dot = 0.95 * self.ee_speed / bound
                v_p = np.minimum(v_p, np.maximum(np.abs(dq) * sigma_dot, 1e-9))
        a_p, j_p = self._headroom(v_p)
        inp = InputParameter(6)
        inp.current_position = list(q_from)
        inp.current_velocity = [0.0] * 6
        inp.current_acceleration = [0.0] * 6
        inp.target_position = list(q_to)
        inp.target_velocity = [0.0] * 6
        inp.target_acceleration = [0.0] * 6
        inp.max_velocity = list(v_p)
        inp.max_acceleration = list(a_p)
        inp.max_jerk = list(j_p)
        inp.synchronization = Synchronization.Phase
        traj = Trajectory(6)  # a fresh one, never rewritten: a snapshot of the run may hold the last (twin.core.context)
        result = self._otg.calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            return PlanResult("error", message=f"ruckig: {result.name}")
        self._traj = traj
        self._spline = None
        return self._started(q_from, q_to, float(self._traj.duration))

    def _headroom(self, v_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration and jerk left for the planned profile (module docstring)."""
        rho1, rho2 = self.override_limits.rate, self.override_limits.rate_change
        a_p = self._a - v_p * rho1
        return a_p, self._j - 3.0 * a_p * rho1 - v_p * rho2

    def _started(self, q_from: np.ndarray, q_to: np.ndarray, duration: float) -> PlanResult:
        self._q_start, self._q_goal = q_from.copy(), q_to.copy()
        self._duration = duration
        self._planned = True
        self._s = 0.0
        self._clock_in.current_position = [0.0]
        self._last = MotionSample(q_from.copy(), np.zeros(6), np.zeros(6), 0.0, self._last.override, duration <= 0.0)
        return PlanResult("ok", duration=self._duration)

    def plan_path(self, samples: np.ndarray, length: float | None = None) -> PlanResult:
        """Start a move along joint ``samples`` (e.g. ``Kinematics.line``), rest to rest.

        Args:
            samples: (K, 6) joint configurations along the path, the first where
                the arm rests now (within 1e-6 rad).
            length: the path's TCP length in metres, for the speed cap (the
                samples are taken as equally spaced along it); measured from
                the samples when ``None``.
        """
        if not self._last.finished:
            return PlanResult("error", message="a move is still running")
        qs = np.asarray(samples, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != 6 or len(qs) < 2:
            return PlanResult("error", message="path needs at least two 6-joint samples")
        if np.max(np.abs(qs[0] - self._q_goal)) > 1e-6:
            return PlanResult("error", message="path does not start where the arm rests")
        sigma = np.linspace(0.0, 1.0, len(qs))
        spline = not_a_knot(sigma, qs)  # scipy's CubicSpline(sigma, qs, axis=0), twin.core.cell.spline
        dense = np.linspace(0.0, 1.0, max(8 * len(qs), 64))
        d1, d2, d3 = (np.abs(spline(dense, k)).max(axis=0) + 1e-12 for k in (1, 2, 3))
        if length is None:
            pts = np.array([self.kin.tcp_position(q) for q in qs])
            length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        v_p = self._v_max.copy()
        a_p, j_p = self._headroom(v_p)
        sd = float(np.min(v_p / d1))
        if self.ee_speed is not None and length > 1e-12:
            sd = min(sd, 0.95 * self.ee_speed / length)
        sdd = float(np.min((a_p - d2 * sd * sd) / d1))
        sddd = float(np.min((j_p - d3 * sd**3 - 3.0 * d2 * sd * sdd) / d1))
        if sdd <= 0 or sddd <= 0:
            return PlanResult("error", message="path too curved for the joint limits")
        inp = InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [1.0], [0.0], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [sd], [sdd], [sddd]
        traj = Trajectory(1)
        result = self._otg1.calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            return PlanResult("error", message=f"ruckig: {result.name}")
        self._traj1 = traj
        self._spline = spline
        return self._started(qs[0], qs[-1], float(self._traj1.duration))

    def _profile(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position and its first two derivatives with respect to the trajectory clock."""
        if self._spline is None:
            pos, vel, acc = self._traj.at_time(s)
            return np.asarray(pos), np.asarray(vel), np.asarray(acc)
        (sig,), (sig_d,), (sig_dd,) = self._traj1.at_time(s)
        sig = min(max(sig, 0.0), 1.0)
        q0, q1, q2 = self._spline.derivatives_at(sig)
        return q0, q1 * sig_d, q2 * sig_d * sig_d + q1 * sig_dd

    # --- online ---------------------------------------------------------------------

    def steady(self, override: float = 1.0) -> bool:
        """The trajectory clock already runs at ``override`` with no acceleration left: until the override
        changes, each control cycle advances ``s`` by ``override * dt`` exactly, nothing else."""
        target = float(min(max(override, 0.0), 1.0))
        return self._clock_in.current_velocity[0] == target and self._clock_in.current_acceleration[0] == 0.0

    def _tick_clock(self, target: float) -> tuple[float, float, float]:
        """One control cycle of the trajectory clock: (s, r, r'), unclamped ``s``."""
        cin = self._clock_in
        if cin.current_velocity[0] == target and cin.current_acceleration[0] == 0.0:
            # At its target with no acceleration the velocity-control profile is a straight line: the
            # same answer as Ruckig's, without a round trip through it.
            s = cin.current_position[0] + target * self.dt
            cin.current_position = [s]
            return s, target, 0.0
        cin.target_velocity = [target]
        self._clock.update(cin, self._clock_out)
        if self._clock_out.new_calculation:
            # Ruckig plans again only when its input changed; between two plans it follows the last one, so a
            # restored clock re-plans from this input (twin.core.context) to go on exactly as this one does.
            self._clock_calc = (cin.current_position[0], cin.current_velocity[0], cin.current_acceleration[0],
                                target)
        self._clock_out.pass_to_input(cin)
        out = self._clock_out
        return out.new_position[0], min(max(out.new_velocity[0], 0.0), 1.0), out.new_acceleration[0]

    def play(self, k: int, override: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``k`` control cycles in one go, when they cannot reach the end of the current move (the clock
        runs at most at 1, so ``s + k dt`` short of the duration is enough). The clock still ticks once
        per cycle (it may be ramping under the override); the profile is then evaluated for all ``k`` at
        once. Returns the (k, 6) references ``q, qd, qdd``, the same as ``k`` calls of :meth:`update`,
        or ``None`` when per-cycle updates are needed."""
        if not self._planned or self._last.finished or k < 1:
            return None
        if self._clock_in.current_position[0] + (k + 1) * self.dt >= self._duration:
            return None
        target = float(min(max(override, 0.0), 1.0))
        tick = self._tick_clock
        clock = [tick(target) for _ in range(k)]
        s = [min(max(c[0], 0.0), self._duration) for c in clock]
        full_speed = all(c[1] == 1.0 and c[2] == 0.0 for c in clock)
        if self._spline is None:
            at = self._traj.at_time
            prof = np.array([at(x) for x in s])  # (k, 3, 6): position, velocity, acceleration
            pos, vel, acc = prof[:, 0], prof[:, 1], prof[:, 2]
        else:
            at = self._traj1.at_time
            prof = [at(x) for x in s]
            sig_d = np.array([p[1] for p in prof])  # (k, 1)
            sig_dd = np.array([p[2] for p in prof])
            q0, q1, q2 = self._spline.derivatives_many([min(max(p[0][0], 0.0), 1.0) for p in prof])
            pos, vel, acc = q0, q1 * sig_d, q2 * sig_d * sig_d + q1 * sig_dd
        if full_speed:  # r = 1, r' = 0: the profile's own derivatives (the products below, exactly)
            qd, qdd = vel, acc
        else:
            r = np.array([[c[1]] for c in clock])
            r_dot = np.array([[c[2]] for c in clock])
            qd = vel * r
            qdd = acc * r * r + vel * r_dot
        self._s = s[-1]
        self._last = MotionSample(pos[-1], qd[-1], qdd[-1], self._s, clock[-1][1], False)
        return pos, qd, qdd

    def update(self, override: float = 1.0) -> MotionSample:
        """One control cycle: advance the trajectory clock at the filtered override."""
        target = float(min(max(override, 0.0), 1.0))
        s_clock, r, r_dot = self._tick_clock(target)
        if not self._planned or self._last.finished:
            q = self._q_goal.copy()
            self._last = MotionSample(q, np.zeros(6), np.zeros(6), self._s, r, True)
            return self._last
        s = min(max(s_clock, 0.0), self._duration)
        pos, vel_a, acc_a = self._profile(s)
        finished = s >= self._duration
        q = self._q_goal.copy() if finished else pos
        qd = np.zeros(6) if finished else vel_a * r
        qdd = np.zeros(6) if finished else acc_a * r * r + vel_a * r_dot
        self._s = s
        self._last = MotionSample(q, qd, qdd, s, r, finished)
        return self._last
