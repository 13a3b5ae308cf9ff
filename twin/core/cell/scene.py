"""The MuJoCo cell: UR5 on a table, product fixture, screwdriver, human hand.

``build_spec(product)`` assembles an ``mujoco.MjSpec`` from a
``planner.domain.Product``; ``Cell`` compiles it and is the small run-time API
the twin drives (targets in, poses and contacts out).

Layout (world frame, z up, metres):

* the table top lies at ``cell.table_center`` z; the robot base sits at
  ``cell.robot_base`` (on the table top for the shipped scenarios); a floor
  0.75 m below the top;
* the product fixture at ``cell.product_pose`` is a 5 mm plate under the
  tasks' footprint (it collides) plus a translucent outline of the product
  (visual only, so the tool may reach the screws the outline encloses);
* each task is a *mocap* body ``task_<id>`` whose origin is the task point,
  with a site ``task_<id>`` there and a small geom just below it (a screw head
  whose top is the task point, or a part block);
* the screwdriver hangs on ``tool0``: a housing and a bit along tool0's z axis,
  the tip ``TOOL_TIP_OFFSET`` = 0.16 m out of the flange (site ``tcp``);
* the operator's body is one mocap body per capsule of ``twin.core.body.CAPSULES``
  (trunk, shoulders, neck, head, upper arms, forearms, hands), and the working
  hand's point a mocap body with its safety-range sphere; the robot's links and
  the screwdriver carry bounding capsules of their collision meshes
  (``twin.core.cell.proximity``). None of these collide (contype = conaffinity = 0):
  the body is measured against the robot, it exerts no forces.

Run-time changes never recompile the model:

* removing a task moves its mocap body (``data.mocap_pos``) off the fixture to
  a tray slot beside the product and greys it; ``mocap_pos`` is part of
  ``mjSTATE_INTEGRATION``, so ``get_state``/``set_state`` restore removals;
* the safety-range radius is ``model.geom_size`` of the ``hand_sr`` geom.

Control: each joint has a position actuator (``kp``) and a velocity actuator
(``kv``): the joint torque is ``kp (q* - q) + kv (qd* - qd)`` plus gravity
compensation routed through the actuators (``body.gravcomp = 1`` and
``jnt_actgravcomp = 1``), so a smooth reference with its velocity is tracked
without sag. Integrator ``implicitfast`` (the velocity gains act implicitly),
timestep 2 ms, armature 0.1 kg m^2 on every joint (reflected gear inertia).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from planner.domain import Product, Task
from twin.core.cell.description import (
    FLANGE,
    HOME_Q,
    JOINT_NAMES,
    LINK_NAMES,
    MESH_DIR,
    TOOL_BIT_RADIUS,
    TOOL_HOUSING_LENGTH,
    TOOL_HOUSING_RADIUS,
    TOOL_TIP_OFFSET,
    URDF,
    check_installed,
    resolve_package_path,
)
from twin.core.cell.proximity import HAND_POINT_RADIUS

TIMESTEP = 0.002
ARM_PREFIX = "ur5/"
TABLE_THICKNESS = 0.04
TABLE_HEIGHT = 0.75
PLATE_THICKNESS = 0.005
PLATE_MARGIN = 0.03
SCREW_HEAD_RADIUS = 0.005
SCREW_HEAD_HALF_HEIGHT = 0.002
# A part is marked at its grasp point, small enough to leave its own screws (hdd: 12 mm away) clear.
PART_HALF_SIZE = (0.006, 0.006, 0.003)
HAND_RADIUS = 0.035
ARMATURE = 0.1
# Joint servo gains (N m / rad, N m s / rad): stiff shoulders and elbow, softer wrists.
KP = (6000.0, 6000.0, 4000.0, 800.0, 800.0, 400.0)
KV = (300.0, 300.0, 200.0, 20.0, 20.0, 12.0)
# UR5 joint torque limits of the URDF (N m).
EFFORT = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)

RGBA_TABLE = (0.55, 0.42, 0.30, 1.0)
RGBA_PLATE = (0.35, 0.35, 0.38, 1.0)
RGBA_PRODUCT = (0.80, 0.65, 0.40, 0.25)
RGBA_SCREW = (0.75, 0.75, 0.78, 1.0)
RGBA_RUSTED = (0.55, 0.27, 0.07, 1.0)
RGBA_HAZARD = (0.85, 0.10, 0.10, 1.0)
RGBA_PART = (0.20, 0.40, 0.80, 1.0)
RGBA_REMOVED = (0.40, 0.40, 0.40, 0.6)
RGBA_TOOL = (0.15, 0.15, 0.15, 1.0)
RGBA_BIT = (0.80, 0.80, 0.80, 1.0)
RGBA_HAND = (0.95, 0.75, 0.60, 1.0)
RGBA_SR = (1.0, 0.6, 0.0, 0.15)
RGBA_BODY = (0.95, 0.75, 0.60, 0.9)
RGBA_SAFETY = (0.2, 0.6, 1.0, 0.15)
# Geom groups: 3 the robot's safety capsules (hidden by default in MuJoCo's viewer).
GROUP_SAFETY = 3


def task_body(task_id: str) -> str:
    return f"task_{task_id}"


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def arm_spec() -> mujoco.MjSpec:
    """The UR5 alone from its URDF: STL collision meshes, gravity compensation, armature."""
    check_installed()
    arm = mujoco.MjSpec.from_file(str(URDF))
    arm.compiler.fusestatic = False  # keep ee_link and tool0 as bodies
    for mesh in arm.meshes:
        mesh.file = str(resolve_package_path(mesh.file))
    for geom in arm.geoms:
        geom.name = f"{geom.parent.name}_collision"
    for body in arm.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
    for joint, effort in zip(arm.joints, EFFORT, strict=True):
        joint.armature = ARMATURE
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.actfrcrange = [-effort, effort]
        joint.actgravcomp = True
    return arm


def _add_tool(arm: mujoco.MjSpec) -> None:
    flange = arm.body(FLANGE)
    tool = flange.add_body(name="screwdriver", gravcomp=1.0)
    tool.add_geom(
        name="tool_housing",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[0, 0, 0.0, 0, 0, TOOL_HOUSING_LENGTH],
        size=[TOOL_HOUSING_RADIUS, 0, 0],
        rgba=RGBA_TOOL,
        mass=0.8,
    )
    tool.add_geom(
        name="tool_bit",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[0, 0, TOOL_HOUSING_LENGTH, 0, 0, TOOL_TIP_OFFSET],
        size=[TOOL_BIT_RADIUS, 0, 0],
        rgba=RGBA_BIT,
        mass=0.02,
    )
    tool.add_site(name="tcp", pos=[0, 0, TOOL_TIP_OFFSET], size=[0.003, 0, 0], rgba=(1, 0, 0, 1))


def _add_safety_capsules(arm: mujoco.MjSpec) -> None:
    """The bounding capsules of the links and the screwdriver (``twin.core.cell.proximity.robot_capsules``): massless,
    contact-free geoms the whole-body distance is measured to."""
    from twin.core.cell.proximity import robot_capsules

    for cap in robot_capsules():
        arm.body(cap.body).add_geom(
            name=safety_geom(cap.link), type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*cap.a, *cap.b],
            size=[cap.radius, 0, 0], rgba=RGBA_SAFETY, contype=0, conaffinity=0, density=0, group=GROUP_SAFETY,
        )


def human_body(capsule: str) -> str:
    """The MuJoCo body and geom of a body capsule."""
    return f"human_{capsule}"


def safety_geom(link: str) -> str:
    """The MuJoCo geom of a robot link's bounding capsule (under the arm prefix)."""
    return f"{link}_safety"


def _product_frame(product: Product) -> tuple[np.ndarray, float]:
    x, y, z, yaw_deg = product.cell.product_pose
    return np.array([x, y, z], dtype=float), math.radians(yaw_deg)


def _to_product(points: np.ndarray, origin: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    rel = points - origin
    return np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], axis=1)


def _task_rgba(task: Task) -> tuple[float, float, float, float]:
    if task.kind == "part":
        return RGBA_PART
    if task.hazardous:
        return RGBA_HAZARD
    return RGBA_RUSTED if task.rusted else RGBA_SCREW


def tray_slot(product: Product, index: int) -> np.ndarray:
    """Where removed task ``index`` is put: a row beside the fixture, on the table."""
    cell = product.cell
    cx, cy, top = cell.table_center
    sx, sy = cell.table_size
    x = cx + sx / 2 - 0.08
    y = cy - sy / 2 + 0.06 + 0.03 * index
    return np.array([x, y, top + 2 * SCREW_HEAD_HALF_HEIGHT + 0.002 + 2 * PART_HALF_SIZE[2]])


def build_spec(product: Product) -> mujoco.MjSpec:
    """The whole cell as an uncompiled ``MjSpec`` (see the module docstring)."""
    cell = product.cell
    spec = mujoco.MjSpec()
    spec.modelname = f"hrc_cell_{product.name}"
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    world = spec.worldbody
    world.add_light(name="sun", pos=[0.5, 0.0, 2.5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)

    cx, cy, top = cell.table_center
    sx, sy = cell.table_size
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[cx, cy, top - TABLE_HEIGHT], size=[2, 2, 0.05],
        rgba=(0.8, 0.8, 0.8, 1),
    )
    world.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[cx, cy, top - TABLE_THICKNESS / 2],
        size=[sx / 2, sy / 2, TABLE_THICKNESS / 2], rgba=RGBA_TABLE,
    )
    for i, (lx, ly) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        world.add_geom(
            name=f"table_leg_{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[cx + lx * (sx / 2 - 0.03), cy + ly * (sy / 2 - 0.03), top - TABLE_HEIGHT / 2],
            size=[0.02, 0.02, TABLE_HEIGHT / 2 - TABLE_THICKNESS / 2], rgba=RGBA_TABLE, contype=0, conaffinity=0,
        )

    # Product fixture: plate under the footprint of the tasks, outline as a visual box.
    origin, yaw = _product_frame(product)
    pts = np.array([t.position for t in product.tasks], dtype=float).reshape(-1, 3)
    local = _to_product(pts, origin, yaw) if len(pts) else np.zeros((1, 3))
    lo, hi = local.min(axis=0), local.max(axis=0)
    centre = (lo + hi) / 2
    half = (hi - lo) / 2 + PLATE_MARGIN
    fixture = world.add_body(name="product", pos=[origin[0], origin[1], top], quat=_yaw_quat(yaw))
    fixture.add_geom(
        name="fixture_plate", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[centre[0], centre[1], PLATE_THICKNESS / 2],
        size=[half[0], half[1], PLATE_THICKNESS / 2], rgba=RGBA_PLATE,
    )
    outline_h = max(float(hi[2] + origin[2] - top) / 2, 0.005)
    fixture.add_geom(
        name="product_outline", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[centre[0], centre[1], outline_h],
        size=[half[0] - 0.01, half[1] - 0.01, outline_h], rgba=RGBA_PRODUCT, contype=0, conaffinity=0, group=1,
    )

    # One mocap body per task: origin at the task point, geom just below it.
    for task in product.tasks:
        body = world.add_body(name=task_body(task.id), mocap=True, pos=list(task.position), quat=_yaw_quat(yaw))
        body.add_site(name=task_body(task.id), size=[0.002, 0, 0], rgba=(0, 1, 0, 0.5))
        if task.kind == "screw":
            body.add_geom(
                name=task_body(task.id), type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                pos=[0, 0, -SCREW_HEAD_HALF_HEIGHT], size=[SCREW_HEAD_RADIUS, SCREW_HEAD_HALF_HEIGHT, 0],
                rgba=_task_rgba(task),
            )
        else:
            body.add_geom(
                name=task_body(task.id), type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=[0, 0, -PART_HALF_SIZE[2]], size=list(PART_HALF_SIZE), rgba=_task_rgba(task),
            )

    # The operator's body: one mocap body per capsule (posed every step from the body points), none colliding.
    from twin.core import body as bodymod

    for cap in bodymod.CAPSULES:
        part = world.add_body(name=human_body(cap.name), mocap=True, pos=list(cell.human_start))
        gtype = mujoco.mjtGeom.mjGEOM_SPHERE if cap.is_sphere else mujoco.mjtGeom.mjGEOM_CAPSULE
        part.add_geom(name=human_body(cap.name), type=gtype, size=[cap.radius(bodymod.REFERENCE_STATURE), 0.05, 0],
                      rgba=RGBA_BODY, contype=0, conaffinity=0, density=0)
    # The working hand's point and its safety range (visual only).
    hand = world.add_body(name="hand", mocap=True, pos=list(cell.human_start))
    hand.add_geom(
        name="hand", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[HAND_POINT_RADIUS, 0, 0], rgba=RGBA_HAND,
        contype=0, conaffinity=0, group=GROUP_SAFETY,
    )
    hand.add_geom(
        name="hand_sr", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cell.sr1, 0, 0], rgba=RGBA_SR,
        contype=0, conaffinity=0, group=2, castshadow=0,
    )

    # The UR5 with its screwdriver, mounted at robot_base.
    arm = arm_spec()
    _add_tool(arm)
    _add_safety_capsules(arm)
    mount = world.add_frame(name="robot_mount", pos=list(cell.robot_base))
    spec.attach(arm, frame=mount, prefix=ARM_PREFIX)
    # The shoulder turns right above its mount on the table top: that touch is the mount itself.
    spec.add_exclude(bodyname1="world", bodyname2=ARM_PREFIX + "shoulder_link")

    # Six position actuators first, then six velocity actuators (the keyframe's ctrl order).
    for name, kp in zip(JOINT_NAMES, KP, strict=True):
        pos = spec.add_actuator(name=f"pos_{name}", target=ARM_PREFIX + name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        pos.set_to_position(kp=kp)
        pos.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for name, kv in zip(JOINT_NAMES, KV, strict=True):
        vel = spec.add_actuator(name=f"vel_{name}", target=ARM_PREFIX + name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        vel.set_to_velocity(kv=kv)
        vel.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    q0 = start_q(product)
    spec.add_key(name="home", qpos=list(q0), ctrl=list(q0) + [0.0] * len(q0))
    return spec


def start_q(product: Product) -> tuple[float, ...]:
    """The arm's first pose: its tool straight down at the scenario's ``robot_start``, so the twin starts
    where the planners and the kinematic evaluator believe the robot is; ``HOME_Q`` when that point
    is already the home TCP or cannot be reached with the tool down."""
    from twin.core.cell.kinematics import Kinematics

    kin = Kinematics(product.cell.robot_base)
    target = np.asarray(product.cell.robot_start, dtype=float)
    if np.linalg.norm(kin.tcp_position(np.array(HOME_Q)) - target) < 1e-3:
        return HOME_Q
    ik = kin.solve_down(target)
    return tuple(float(x) for x in ik.q) if ik.status == "ok" else HOME_Q


class Contact(NamedTuple):
    """A pair of contacting geoms by name (body name where the geom has none), sorted."""

    geom1: str
    geom2: str


class Cell:
    """The compiled MuJoCo cell and the handful of things the twin does with it.

    Args:
        product: the product (and cell layout) to build.

    Attributes:
        model: the compiled ``MjModel``.
        data: its ``MjData``.
        spec: the ``MjSpec`` it was compiled from.
    """

    def __init__(self, product: Product):
        self.product = product
        self.spec = build_spec(product)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._jnt = np.array([m.joint(ARM_PREFIX + n).id for n in JOINT_NAMES])
        for j in self._jnt:
            m.jnt_actgravcomp[j] = 1  # the notes' recipe; also set in the spec
        self._qadr = m.jnt_qposadr[self._jnt]
        self._dadr = m.jnt_dofadr[self._jnt]
        self._act_pos = np.array([m.actuator(f"pos_{n}").id for n in JOINT_NAMES])
        self._act_vel = np.array([m.actuator(f"vel_{n}").id for n in JOINT_NAMES])
        self._tcp = m.site(ARM_PREFIX + "tcp").id
        self._links = {n: m.body(ARM_PREFIX + n).id for n in LINK_NAMES}
        self._hand = m.body("hand").mocapid[0]
        self._hand_sr = m.geom("hand_sr").id
        self._task_mocap = {t.id: m.body(task_body(t.id)).mocapid[0] for t in product.tasks}
        self._task_geom = {t.id: m.geom(task_body(t.id)).id for t in product.tasks}
        self._task_rgba = {t.id: m.geom_rgba[self._task_geom[t.id]].copy() for t in product.tasks}
        self._tool_geoms = {m.geom(ARM_PREFIX + "tool_bit").id, m.geom(ARM_PREFIX + "tool_housing").id}
        self._hand_geoms = {m.geom("hand").id, self._hand_sr}
        from twin.core import body as bodymod
        from twin.core.cell.proximity import Proximity, robot_capsules

        human_geoms = [m.geom(human_body(c.name)).id for c in bodymod.CAPSULES]
        self._hand_geoms |= set(human_geoms)
        self.proximity = Proximity(
            m, self.data, human_geoms, [m.body(human_body(c.name)).mocapid[0] for c in bodymod.CAPSULES],
            m.geom("hand").id, self._hand, [m.geom(ARM_PREFIX + safety_geom(c.link)).id for c in robot_capsules()])
        self._home_key = m.key("home").id
        self._acc = np.zeros(m.nv)
        self._force = np.zeros(m.nv)
        # The servo references are written every 2 ms: contiguous index sets as slices (views, no gather).
        self._ix_pos, self._ix_vel, self._ix_dof = (_as_slice(a) for a in (self._act_pos, self._act_vel, self._dadr))
        self._ix_q = _as_slice(self._qadr)
        # The arm's dofs are all of the model's and its position then velocity actuators all of its controls
        # (the cell as built): play writes a physics step's references as one row, the feed-forward in place.
        n = len(JOINT_NAMES)
        ix = (self._ix_pos, self._ix_vel, self._ix_dof)
        self._play_rows = (all(isinstance(x, slice) for x in ix) and m.nu == 2 * n
                           and ix == (slice(0, n), slice(n, 2 * n), slice(0, m.nv)))
        self._dt = float(m.opt.timestep)  # the compiled model's; the cell never changes it
        self._steps = 0
        self.active_task: str | None = None
        self.reset()

    # --- time and state -------------------------------------------------------------

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def steps(self) -> int:
        """Physics steps since the last reset; simulated time is ``steps * timestep``."""
        return self._steps

    @property
    def time(self) -> float:
        return self._steps * self.timestep

    def reset(self) -> None:
        """Back to the ``home`` keyframe, every task on the fixture, hand at human_start."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._home_key)
        for tid in self._task_mocap:
            self._restore_task_look(tid)
        self._steps = 0
        self.active_task = None
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` steps of 2 ms."""
        if n > 0:
            mujoco.mj_step(self.model, self.data, nstep=n)
        self._steps += n

    def get_state(self) -> np.ndarray:
        """Full integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def set_state(self, state: np.ndarray) -> None:
        """Restore a ``get_state`` snapshot (step counter and removed-task looks too)."""
        mujoco.mj_setState(self.model, self.data, np.asarray(state, dtype=float), mujoco.mjtState.mjSTATE_INTEGRATION)
        self._steps = round(self.data.time / self.timestep)
        for tid in self._task_mocap:
            if self.is_removed(tid):
                self.model.geom_rgba[self._task_geom[tid]] = RGBA_REMOVED
            else:
                self._restore_task_look(tid)
        mujoco.mj_forward(self.model, self.data)

    # --- robot ----------------------------------------------------------------------

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._ix_q].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._dadr].copy()

    # Joint speed below which the arm counts as at rest (rad/s): after a move the servo settles below it
    # in about 0.25 s, and from there on a physics step moves the tool by less than 0.1 um.
    REST_SPEED = 1e-6

    def joint_lag(self) -> float:
        """Sum over the arm's joints of |qd| dt: how far the kinematics of the last physics step (the link poses
        read now) may lie behind the joint positions."""
        lag = 0.0  # sum |qd|, in numpy's order, on floats (cheaper than numpy on six of them)
        for v in self.data.qvel[self._ix_dof].tolist():
            lag += abs(v)
        return lag * self._dt

    def at_rest(self) -> bool:
        """The arm's joints are still: skipping its physics steps while it holds changes nothing visible."""
        rest = self.REST_SPEED
        for v in self.data.qvel[self._ix_dof].tolist():
            if not -rest < v < rest:  # an undefined speed is no rest either
                return False
        return True

    def set_joint_targets(self, q: np.ndarray, qd: np.ndarray | None = None, qdd: np.ndarray | None = None) -> None:
        """Servo references: joint positions and (optionally) velocities and accelerations.

        An acceleration reference adds the inertial feed-forward ``M(q) qdd`` as
        ``qfrc_applied`` on the arm's joints (the computed-torque term a servo
        drive would add), which keeps the lag in the jerk phases small.
        """
        d, dof = self.data, self._ix_dof
        d.ctrl[self._ix_pos] = q
        d.ctrl[self._ix_vel] = 0.0 if qd is None else qd
        if qdd is None:
            d.qfrc_applied[dof] = 0.0
        else:
            self._acc.fill(0.0)
            self._acc[dof] = qdd
            mujoco.mj_mulM(self.model, d, self._force, self._acc)
            d.qfrc_applied[dof] = self._force[dof]

    def play(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> None:
        """One physics step per row of the (k, 6) references: :meth:`set_joint_targets` then ``mj_step``,
        with the lookups done once for the batch."""
        m, d, dof = self.model, self.data, self._ix_dof
        ctrl, frc, acc, force = d.ctrl, d.qfrc_applied, self._acc, self._force
        ip, iv = self._ix_pos, self._ix_vel
        step, mul = mujoco.mj_step, mujoco.mj_mulM
        if self._play_rows:
            # ctrl is [q*, qd*] and the arm's accelerations are the whole of M(q) qdd's argument: the same
            # values as below, with two numpy writes a step instead of five.
            for ref, a in zip(np.concatenate((q, qd), axis=1), np.ascontiguousarray(qdd, dtype=float),
                              strict=True):
                ctrl[:] = ref
                mul(m, d, frc, a)
                step(m, d)
            self._steps += len(q)
            return
        acc.fill(0.0)
        for i in range(len(q)):
            ctrl[ip] = q[i]
            ctrl[iv] = qd[i]
            acc[dof] = qdd[i]
            mul(m, d, force, acc)
            frc[dof] = force[dof]
            step(m, d)
        self._steps += len(q)

    def joint_targets(self) -> np.ndarray:
        return self.data.ctrl[self._act_pos].copy()

    def set_joint_positions(self, q: np.ndarray) -> None:
        """Teleport the arm (tests, resets): positions set, velocities zero, targets held."""
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._dadr] = 0.0
        self.set_joint_targets(q)
        mujoco.mj_forward(self.model, self.data)

    def static_boxes(self) -> list[dict]:
        """The table, its legs, the fixture plate and the product outline as world boxes, for viewers:
        ``{name, centre, half_size, quat_xyzw, rgba}``."""
        m, d = self.model, self.data
        out = []
        for g in range(m.ngeom):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX or not (
                    name in ("table", "fixture_plate", "product_outline") or name.startswith("table_leg")):
                continue
            q = np.empty(4)
            mujoco.mju_mat2Quat(q, d.geom_xmat[g])
            out.append({"name": name, "centre": [float(x) for x in d.geom_xpos[g]],
                        "half_size": [float(x) for x in m.geom_size[g]],
                        "quat_xyzw": [float(q[1]), float(q[2]), float(q[3]), float(q[0])],
                        "rgba": [float(x) for x in m.geom_rgba[g]]})
        return out

    def tcp_position(self) -> np.ndarray:
        """World position of the screwdriver tip."""
        return self.data.site_xpos[self._tcp].copy()

    def tcp_axis(self) -> np.ndarray:
        """World direction of the tool axis (tool0 z)."""
        return self.data.site_xmat[self._tcp].reshape(3, 3)[:, 2].copy()

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World pose (position, quaternion w x y z) of each UR5 link, for ``/tf``."""
        return {n: (self.data.xpos[b].copy(), self.data.xquat[b].copy()) for n, b in self._links.items()}

    # --- human ----------------------------------------------------------------------

    def set_hand(self, pos: np.ndarray, radius: float | None = None) -> None:
        """Move the hand mocap body; ``radius`` resizes the safety-range sphere."""
        self.data.mocap_pos[self._hand] = pos
        if radius is not None:
            self.model.geom_size[self._hand_sr, 0] = radius
            self.model.geom_rbound[self._hand_sr] = radius

    def set_body(self, body: np.ndarray, hand: np.ndarray, radius: float | None = None) -> None:
        """Pose the operator's body capsules on ``body`` ((12, >=3) points, ``twin.core.body.BODY_POINTS``) and the
        hand's point at ``hand``; ``radius`` resizes the safety-range sphere."""
        self.proximity.set_body(body, hand)
        if radius is not None:
            self.model.geom_size[self._hand_sr, 0] = radius
            self.model.geom_rbound[self._hand_sr] = radius

    def hand_position(self) -> np.ndarray:
        return self.data.mocap_pos[self._hand].copy()

    def safety_radius(self) -> float:
        return float(self.model.geom_size[self._hand_sr, 0])

    # --- product --------------------------------------------------------------------

    def task_position(self, task_id: str) -> np.ndarray:
        return self.data.mocap_pos[self._task_mocap[task_id]].copy()

    def is_removed(self, task_id: str) -> bool:
        home = np.asarray(self.product.task(task_id).position)
        return bool(np.linalg.norm(self.data.mocap_pos[self._task_mocap[task_id]] - home) > 1e-9)

    def remove_task(self, task_id: str) -> None:
        """The screw or part leaves the fixture: to its tray slot, greyed."""
        if task_id not in self._task_mocap:
            raise KeyError(f"unknown task {task_id!r}")
        self.data.mocap_pos[self._task_mocap[task_id]] = tray_slot(self.product, self.product.index(task_id))
        self.model.geom_rgba[self._task_geom[task_id]] = RGBA_REMOVED
        if self.active_task == task_id:
            self.active_task = None
        mujoco.mj_kinematics(self.model, self.data)

    def _restore_task_look(self, task_id: str) -> None:
        self.model.geom_rgba[self._task_geom[task_id]] = self._task_rgba[task_id]

    # --- contacts -------------------------------------------------------------------

    def _geom_name(self, g: int) -> str:
        name = self.model.geom(g).name
        return name or self.model.body(self.model.geom_bodyid[g]).name

    def contacts(self, target: str | None = None) -> list[Contact]:
        """Active contacts, less the tool touching the task it works on and the hand.

        Args:
            target: the task whose screw or part the tool may touch; defaults to
                ``active_task`` (set by the task executor while it works there).
        """
        target = self.active_task if target is None else target
        allowed = self._task_geom.get(target) if target is not None else None
        out: list[Contact] = []
        ncon = self.data.ncon
        if ncon == 0:
            return out
        for g1, g2 in self.data.contact.geom[:ncon].tolist():
            if g1 in self._hand_geoms or g2 in self._hand_geoms:
                continue
            if allowed is not None and {g1, g2} & {allowed} and {g1, g2} & self._tool_geoms:
                continue
            a, b = sorted((self._geom_name(g1), self._geom_name(g2)))
            out.append(Contact(a, b))
        return out

    # --- export ---------------------------------------------------------------------

    def save_mjcf(self, path: str | Path) -> Path:
        """Write the compiled model as MJCF, the STLs copied beside it (relative paths)."""
        path = Path(path)
        mesh_out = path.parent / "meshes"
        mesh_out.mkdir(parents=True, exist_ok=True)
        xml = self.spec.to_xml()
        for stl in sorted(MESH_DIR.glob("*.stl")):
            shutil.copy2(stl, mesh_out / stl.name)
            xml = xml.replace(str(stl), f"meshes/{stl.name}")
        if str(MESH_DIR) in xml:
            raise RuntimeError("a mesh path into the package is left in the MJCF")
        path.write_text(xml)
        return path


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice where it is a contiguous ascending run, else unchanged."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index
