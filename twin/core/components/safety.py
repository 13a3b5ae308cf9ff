"""Speed and separation monitoring (SSM) after ISO/TS 15066 over the whole robot and the whole body, plus
001's safety ranges and the contact limits of power and force limiting.

Protective separation distance (ISO/TS 15066:2016, clause 5.5.4.2.3, Formula (1), with constant speeds
over the reaction and stopping intervals)::

    S_p = v_h * (T_r + T_s)          # S_h: the human approaches meanwhile
        + v_r * T_r                  # S_r: the robot travels before it reacts
        + v_r * T_s / 2              # S_s: constant deceleration to rest
        + C + Z_d + Z_r              # intrusion distance and uncertainties

It is held against the **minimum distance between any part of the robot and any part of the person**
(clause 5.5.4.1): the robot's links and screwdriver against the operator's trunk, shoulders, neck, head,
upper arms, forearms and hands (``twin.core.cell.proximity``, ``twin.core.body``), surface to surface.

- ``v_h``: the speed of the closest human part **toward the robot** (the velocity of the closest point on
  the closest body capsule, from the FMU's point velocities, along the line to the robot's closest point),
  with a floor of ``v_h_floor`` = 0.25 m/s; ``v_h_model = "iso13855"`` uses ISO 13855's assumed approach
  speeds instead, 2.0 m/s for a hand or arm part and 1.6 m/s for the trunk, neck and head (clause 5.5.4.2.3
  allows either: measured speeds where the application is known, the default values where it is not).
- ``v_r``: the speed of the robot's closest point (its link's velocity at that point), not the TCP's;
  the whole speed, not its component toward the person, which is the conservative reading.
- ``T_r = 0.10 s``: monitor + controller reaction (one 10 ms macro step plus the controller's cycle,
  rounded up generously); ``T_s = 0.15 s``: UR5 stop time from the low speeds used here (UR's
  stop-category-1 data give well under 0.2 s below 0.25 m/s); ``C = 0.05 m`` (intrusion),
  ``Z_d + Z_r = 0.02 m``.

Behaviour: the robot's speed override (Ruckig time scaling, see ``twin.core.cell.motion``) is 1 when every
margin exceeds ``slow_band``, falls linearly to 0 at a zero margin, and is 0 (protective stop) below it;
it comes back only once the margin exceeds ``resume_margin`` (hysteresis, so the robot does not chatter
at the boundary).

Hard limit (001 Eq. 1, Table 6): the human's safety range SR1/SR2 is a range around the hand, as 001
defines it, now held against the whole robot: the robot must be at rest before any part of it enters it,
so the monitor stops when the distance from the hand's point to the robot's surface falls below
``SR + Z + v_r,hand * (T_r + T_s / 2)`` (``v_r,hand``: the speed of the robot's point closest to the hand).
The two margins -- the body's to S_p, the hand's to that range -- are taken together: the smaller rules.
``stop_distance`` reports it on the body's scale (the separation at which the robot stops).

Violations (typed, ``planner.rules.ViolationKind``, each naming the pair: human part, robot link):

- ``ssm``: the robot moving faster than ``stop_speed_tol`` inside S_p of the body, or inside the safety
  range of the hand (the monitor did not stop it in time), or into the body (a negative distance);
- ``contact``: the robot moving with a part of it within ``contact_distance`` (touching or nearly
  touching) of a body region faster than that region's permissible speed (ISO/TS 15066 Annex A,
  ``planner.contact``; the approach speed of the pair against the transient limit: a body part in free
  space can recoil).

A hand that walks into a robot standing still is not a violation: the robot did nothing.

The ``safety`` component: whole-body speed and separation monitoring with the safety range in force.

It measures (``measure``): the body's capsules against the robot's (``twin.core.cell.proximity``, MuJoCo's
distance), the closest pair's speeds -- the human point's toward the robot, from the FMU's point
velocities, and the robot point's, from MuJoCo's link velocity -- and the hand's point against the robot;
then the monitor (``twin.core.components.safety``) turns that into the override, stops and violations. Which range applies
is the rule book's (``planner.rules.safety_range``: SR2 while the human works on or heads to a rusted
screw), over the ranges in ``sr_cell`` that a supervisor may change live. It is evaluated whenever the
body or the arm can have moved; the steps the master skips are counted, not evaluated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from planner import contact as pfl
from planner import rules
from planner.rules import ViolationKind
from twin.core import body as bodymod
from twin.core.context import run_state

ARM_PARTS = frozenset({"left_upper_arm", "right_upper_arm", "left_forearm", "right_forearm", "left_hand",
                       "right_hand"})
ISO13855_ARM_SPEED = 2.0
ISO13855_BODY_SPEED = 1.6


@dataclass(frozen=True)
class SSMConfig:
    v_h_floor: float = 0.25
    v_h_model: Literal["measured", "iso13855"] = "measured"
    t_react: float = 0.10
    t_stop: float = 0.15
    intrusion: float = 0.05
    uncertainty: float = 0.02
    slow_band: float = 0.10
    resume_margin: float = 0.03
    stop_speed_tol: float = 0.02
    # "Touches or nearly touches": a pair closer than this is a contact for power and force limiting (m).
    contact_distance: float = 0.005
    robot_mass_kg: float = pfl.UR5_EFFECTIVE_MASS_KG


@dataclass(frozen=True)
class Separation:
    """What the monitor measures in one step.

    ``distance``: minimum surface distance between the robot and the body (negative: interpenetration), between
    ``human_part`` and ``robot_link``; ``v_h``: that human point's speed toward the robot (m/s, >= 0); ``v_r``:
    the robot point's speed; ``approach``: how fast the pair closes (m/s, > 0 approaching), for contacts;
    ``region``: the ISO/TS 15066 region at the human point. ``hand_distance``: the hand's point to the robot's
    surface (``hand_link``), ``v_r_hand`` the speed of that robot point.
    """

    distance: float
    human_part: str
    robot_link: str
    v_h: float
    v_r: float
    approach: float
    region: str
    hand_distance: float
    hand_link: str
    v_r_hand: float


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
    violations: tuple[tuple[ViolationKind, str], ...]
    human_part: str = ""
    robot_link: str = ""
    hand_separation: float = math.inf
    contact: pfl.ContactCheck | None = None
    hand_stop_distance: float = 0.0  # how close the robot's surface may come to the hand's point (001's range)


class SafetyMonitor:
    """Stateful SSM monitor; one ``check`` per macro step."""

    def __init__(self, config: SSMConfig | None = None):
        self.config = config or SSMConfig()
        self.stopped = False
        self.min_separation = float("inf")
        self.stops = 0
        self.time_in_stop_steps = 0

    def human_speed(self, v_h: float, human_part: str) -> float:
        """The approach speed S_h is computed with: measured (with the floor) or ISO 13855's."""
        c = self.config
        if c.v_h_model == "iso13855":
            return ISO13855_ARM_SPEED if human_part in ARM_PARTS else ISO13855_BODY_SPEED
        return max(v_h, c.v_h_floor)

    def protective_distance(self, v_h: float, v_r: float, human_part: str = "") -> float:
        c = self.config
        v_h = self.human_speed(v_h, human_part)
        return v_h * (c.t_react + c.t_stop) + v_r * c.t_react + v_r * c.t_stop / 2 + c.intrusion + c.uncertainty

    def range_distance(self, safety_range: float, v_r_hand: float) -> float:
        """How close the robot's surface may come to the hand's point: 001's range plus what it travels stopping."""
        c = self.config
        return safety_range + c.uncertainty + v_r_hand * (c.t_react + c.t_stop / 2)

    def check(self, sep: Separation, safety_range: float, robot_active: bool) -> SafetyStatus:
        """``sep``: this step's measurement; ``robot_active``: the robot is executing a task (only an active
        robot is stopped or slowed)."""
        c = self.config
        d = sep.distance
        s_p = self.protective_distance(sep.v_h, sep.v_r, sep.human_part)
        s_sr = self.range_distance(safety_range, sep.v_r_hand)
        margin = min(d - s_p, sep.hand_distance - s_sr)
        self.min_separation = min(self.min_separation, d)
        was = self.stopped
        if not robot_active:
            self.stopped = False
        elif self.stopped:
            self.stopped = margin < c.resume_margin
        else:
            self.stopped = margin < 0.0
        if self.stopped:
            override = 0.0
            self.time_in_stop_steps += 1
        elif robot_active and margin < c.slow_band:
            override = margin / c.slow_band
        else:
            override = 1.0
        violations: list[tuple[ViolationKind, str]] = []
        pair = f"{sep.robot_link} to the operator's {sep.human_part}"
        if sep.v_r > c.stop_speed_tol and d < 0.0:
            violations.append((ViolationKind.SSM, f"robot moving at {sep.v_r:.3f} m/s into the operator: {pair} "
                                                  f"{-d:.3f} m deep"))
        elif sep.v_r > c.stop_speed_tol and d < s_p:
            violations.append((ViolationKind.SSM, f"robot moving at {sep.v_r:.3f} m/s inside the protective "
                                                  f"distance {s_p:.3f} m: {pair} {d:.3f} m"))
        if sep.v_r_hand > c.stop_speed_tol and sep.hand_distance < safety_range:
            violations.append((ViolationKind.SSM, f"robot moving at {sep.v_r_hand:.3f} m/s with its "
                                                  f"{sep.hand_link} {sep.hand_distance:.3f} m from the hand, "
                                                  f"inside its safety range {safety_range:.2f} m"))
        touch = None
        if sep.v_r > c.stop_speed_tol and d < c.contact_distance:
            # ISO/TS 15066 Annex A: the pair's approach speed against the region's transient limit.
            touch = pfl.assess_contact(sep.region, max(sep.approach, 0.0), sep.robot_link, sep.human_part,
                                       robot_mass_kg=c.robot_mass_kg, transient=True)
            if not touch.ok:
                violations.append((ViolationKind.CONTACT, touch.detail()))
        started = self.stopped and not was
        if started:
            self.stops += 1
        return SafetyStatus(d, s_p, d - margin, max(0.0, min(1.0, override)), self.stopped, started,
                            was and not self.stopped, tuple(violations), sep.human_part, sep.robot_link,
                            sep.hand_distance, touch, s_sr)


@run_state("sr_cell", "sr_now", "override", "status", "last_stop_distance", "separation", "closest", "_measured_at")
class SafetyComponent:
    def __init__(self, config: SSMConfig | None, sr_cell):
        self.monitor = SafetyMonitor(config)
        self.sr_cell = sr_cell
        self.sr_now = sr_cell.sr1
        self.override = 1.0  # for the robot's next step: one step old, within the reaction time T_r
        self.status: SafetyStatus | None = None
        self.last_stop_distance = 0.0
        self.separation: Separation | None = None  # the last measurement
        self.closest = None  # the last closest pair (twin.core.cell.proximity.Closest), for the recorder
        self._measured_at: tuple | None = None
        self.u = None  # the inputs, wired by the diagram (bind): the body, the hand, the arm, the ledger's tasks

    def bind(self, u, send) -> None:  # noqa: ARG002 - the monitor sends no events
        self.u = u

    def range_in_force(self) -> float:
        """The human's safety range in force now, for the task the ledger says the human has (with the ranges
        a supervisor may have changed)."""
        return rules.safety_range(self.sr_cell, self.u.human_task())

    def clearances(self) -> tuple[float, float]:
        """How far the body (surface to surface) and the hand's point must stay from the robot's swept path for
        it to pass without a stop: the protective distance at the floor speed and twice the tool's speed cap,
        and the larger safety range plus the uncertainty, each with the monitor's resume margin and half its
        slow band."""
        c = self.monitor.config
        margins = c.resume_margin + c.slow_band / 2
        body = self.monitor.protective_distance(0.0, 2.0 * self.sr_cell.ee_speed) + margins
        hand = max(self.sr_cell.sr2 + c.uncertainty, body) + margins
        return body, hand

    def robot_moving(self) -> bool:
        """Whether the robot's point at the closest pair moves faster than the monitor's standstill tolerance."""
        return self.separation.v_r > self.monitor.config.stop_speed_tol

    def measure(self) -> Separation:
        """The whole body against the whole robot now, as the inputs give them (the last measurement when neither
        moved since)."""
        u = self.u
        cell, body, robot_busy = u.arm(), u.body(), u.robot_busy()
        key = (u.body_version(), cell.steps, robot_busy)
        if key == self._measured_at and self.separation is not None:
            return self.separation
        prox = cell.proximity
        prox.set_body(body, u.hand())
        cl, hc = prox.measure(cell.joint_positions(), cell.joint_lag())
        # The human point's velocity: a rigid segment's point at a fixed fraction moves with the blend of its ends'.
        i = bodymod.CAPSULE_INDEX[cl.human_part]
        s = cl.s
        ha = body[bodymod.CAPSULE_A[i], 3:6].tolist()
        hb = body[bodymod.CAPSULE_B[i], 3:6].tolist()
        vh = [(1.0 - s) * x + s * y for x, y in zip(ha, hb, strict=True)]
        # Toward the robot: from the human point to the robot point (reversed when they interpenetrate).
        ph, pr = cl.p_human.tolist(), cl.p_robot.tolist()
        u = [pr[0] - ph[0], pr[1] - ph[1], pr[2] - ph[2]]
        norm = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        if norm > 1e-9:
            sign = 1.0 if cl.distance >= 0 else -1.0
            u = [sign * x / norm for x in u]
        else:
            centre = ((body[bodymod.CAPSULE_A[i], :3] + body[bodymod.CAPSULE_B[i], :3]) / 2).tolist()
            u = [pr[k] - centre[k] for k in range(3)]
            n2 = max(math.sqrt(sum(x * x for x in u)), 1e-9)
            u = [x / n2 for x in u]
        v_h = max(0.0, vh[0] * u[0] + vh[1] * u[1] + vh[2] * u[2])
        if robot_busy:
            vr = prox.robot_point_velocity(cl.robot_link, cl.p_robot)
            v_r = math.sqrt(vr[0] * vr[0] + vr[1] * vr[1] + vr[2] * vr[2])
            vrh = prox.robot_point_velocity(hc.robot_link, hc.p_robot)
            v_r_hand = math.sqrt(vrh[0] * vrh[0] + vrh[1] * vrh[1] + vrh[2] * vrh[2])
        else:
            # An arm with no task holds its reference: its residual settling motion is no approach (and lock-step,
            # which steps it, agrees with the event-driven master, which does not).
            vr = (0.0, 0.0, 0.0)
            v_r = v_r_hand = 0.0
        approach = sum((vh[k] - vr[k]) * u[k] for k in range(3))
        region = bodymod.region_at(cl.human_part, cl.p_human, body)
        sep = Separation(float(cl.distance), cl.human_part, cl.robot_link, v_h, v_r, approach, region,
                         float(hc.distance), hc.robot_link, v_r_hand)
        self.separation, self.closest, self._measured_at = sep, cl, key
        return sep

    def check(self, sep: Separation) -> SafetyStatus:
        """The monitor on ``sep`` with the safety range in force (ISO/TS 15066 5.5.4; 001 Eq. 1)."""
        self.sr_now = sr = self.range_in_force()
        status = self.monitor.check(sep, sr, robot_active=self.u.robot_busy())
        self.override = status.override
        self.status = status
        self.last_stop_distance = status.stop_distance
        return status

    def count_stopped(self, k: int) -> None:
        """``k`` more steps of a stop that holds (skipped steps are counted, not evaluated)."""
        self.monitor.time_in_stop_steps += k
