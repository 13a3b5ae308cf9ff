"""Speed and separation monitoring (SSM) after ISO/TS 15066, plus 001's safety ranges.

Protective separation distance (ISO/TS 15066:2016, clause 5.5.4, Eq. 1, with
constant speeds over the reaction and stopping intervals)::

    S_p = v_h * (T_r + T_s)          # S_h: the human approaches meanwhile
        + v_r * T_r                  # S_r: the robot travels before it reacts
        + v_r * T_s / 2              # S_s: constant deceleration to rest
        + C + Z_d + Z_r              # intrusion distance and uncertainties

Values (``SSMConfig`` defaults, all overridable):

- ``v_h``: the operator's directed speed toward the robot. The twin measures
  the modelled hand directly (the FMU's ``hand_speed_now``), so S_h uses the
  measured speed with a floor of 0.25 m/s instead of ISO 13855's unmeasured
  1.6 m/s: the hand model moves at 0.10 m/s (001 Table 6) and 1.6 m/s would
  freeze a table-top cell permanently. Raise the floor for a risk assessment.
- ``T_r = 0.10 s``: monitor + controller reaction (one 10 ms macro step plus
  the controller's cycle, rounded up generously).
- ``T_s = 0.15 s``: UR5 stop time from the low TCP speeds used here (the
  cap is 0.05 m/s; UR's stop-category-1 data give well under 0.2 s below
  0.25 m/s).
- ``C = 0.05 m`` (hand intrusion), ``Z_d + Z_r = 0.02 m``.

Behaviour: the robot's speed override (Ruckig time scaling, see
``twin.cell.motion``) is 1 when the separation exceeds ``S_p + slow_band``,
falls linearly to 0 at ``S_p``, and is 0 (protective stop) below it; it
comes back only once the separation exceeds ``S_p + resume_margin``
(hysteresis, so the robot does not chatter at the boundary).

Hard limit (001 Eq. 1, Table 6): the human's safety range SR1/SR2 around the
hand. The robot must be at rest before its tool can enter it, so the monitor
stops on ``S_stop = max(S_p, SR + Z + v_r * (T_r + T_s / 2))`` -- whichever
is larger, the ISO distance or the safety range plus the distance the robot
still travels while stopping. A violation is a robot moving faster than
``stop_speed_tol`` inside S_p or inside the safety range (the monitor did not
stop it in time). A hand that walks into a robot standing still is logged as
a ``safety_range_entered`` warning, not a violation: the robot did nothing.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SSMConfig:
    v_h_floor: float = 0.25
    t_react: float = 0.10
    t_stop: float = 0.15
    intrusion: float = 0.05
    uncertainty: float = 0.02
    slow_band: float = 0.10
    resume_margin: float = 0.03
    stop_speed_tol: float = 0.02


@dataclass(frozen=True)
class SafetyStatus:
    """What the loop must obey this step."""

    separation: float
    protective_distance: float
    stop_distance: float
    override: float
    stopped: bool
    stop_started: bool
    stop_ended: bool
    violations: tuple[str, ...]


class SafetyMonitor:
    """Stateful SSM monitor; one ``check`` per macro step."""

    def __init__(self, config: SSMConfig | None = None):
        self.config = config or SSMConfig()
        self.stopped = False
        self.min_separation = float("inf")
        self.stops = 0
        self.time_in_stop_steps = 0

    def protective_distance(self, v_h: float, v_r: float) -> float:
        c = self.config
        v_h = max(v_h, c.v_h_floor)
        return v_h * (c.t_react + c.t_stop) + v_r * c.t_react + v_r * c.t_stop / 2 + c.intrusion + c.uncertainty

    def check(self, separation: float, v_h: float, v_r: float, safety_range: float,
              robot_active: bool) -> SafetyStatus:
        """``separation``: hand-to-tool distance; ``v_r``: current TCP speed; ``robot_active``: the
        robot is executing a task (only an active robot is stopped or slowed)."""
        c = self.config
        s_p = self.protective_distance(v_h, v_r)
        s_stop = max(s_p, safety_range + c.uncertainty + v_r * (c.t_react + c.t_stop / 2))
        self.min_separation = min(self.min_separation, separation)
        was = self.stopped
        if not robot_active:
            self.stopped = False
        elif self.stopped:
            self.stopped = separation < s_stop + c.resume_margin
        else:
            self.stopped = separation < s_stop
        if self.stopped:
            override = 0.0
            self.time_in_stop_steps += 1
        elif robot_active and separation < s_stop + c.slow_band:
            override = (separation - s_stop) / c.slow_band
        else:
            override = 1.0
        violations = []
        moving = v_r > c.stop_speed_tol
        if moving and separation < safety_range:
            violations.append(f"robot moving at {v_r:.3f} m/s with the tool {separation:.3f} m from the hand, "
                              f"inside its safety range {safety_range:.2f} m")
        elif moving and separation < s_p:
            violations.append(f"robot moving at {v_r:.3f} m/s inside the protective distance {s_p:.3f} m")
        started = self.stopped and not was
        if started:
            self.stops += 1
        return SafetyStatus(separation, s_p, s_stop, max(0.0, min(1.0, override)), self.stopped, started,
                            was and not self.stopped, tuple(violations))
