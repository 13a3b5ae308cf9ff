"""Pre-run checks of a product against the robot cell."""

from __future__ import annotations

import numpy as np

from planner.domain import Product
from planner.rules import robot_may_do
from twin.core.cell.kinematics import Kinematics

DEFAULT_APPROACH_HEIGHT = 0.10


def check_reachability(
    product: Product,
    kin: Kinematics | None = None,
    *,
    approach_height: float = DEFAULT_APPROACH_HEIGHT,
    clearance_z: float | None = None,
) -> list[str]:
    """One line per task the robot must be able to reach but cannot.

    A task the robot may do (``robot_may_do``) must be reachable twice, as the
    executor does it: the approach pose (tool down, ``approach_height`` above
    the task point and no lower than ``clearance_z``) from home, then the task
    point from the approach pose, both inside the working envelope.

    Args:
        product: the product and its cell.
        kin: kinematics to use (default: one at the product's robot base).
        approach_height: as ``RobotTaskExecutor``.
        clearance_z: as ``RobotTaskExecutor`` (default highest task + 0.05 m).
    """
    tops = [t.position[2] for t in product.tasks]
    floor_z = (max(tops) + 0.05 if tops else 0.0) if clearance_z is None else clearance_z
    points = tuple((t.id, t.name, tuple(map(float, t.position))) for t in product.tasks if robot_may_do(t, product.cell))
    key = (product.name, tuple(map(float, product.cell.robot_base)), points, float(approach_height), float(floor_z),
           None if kin is None else kin.ranges.tobytes())
    if key not in _CHECKED:
        # A pure function of the key: a sweep checks its product once per process, not once per episode.
        _CHECKED[key] = _check(key, kin or Kinematics(product.cell.robot_base))
    return list(_CHECKED[key])


_CHECKED: dict[tuple, tuple[str, ...]] = {}


def _check(key: tuple, kin: Kinematics) -> tuple[str, ...]:
    name, _, points, approach_height, floor_z, _ = key
    problems: list[str] = []
    for tid, tname, pos in points:
        p = np.asarray(pos, dtype=float)
        where = f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m"
        app = kin.solve_down([p[0], p[1], max(p[2] + approach_height, floor_z)], kin.home)
        if not app.ok:
            problems.append(
                f"{name}: task {tid} ({tname}): approach pose above {where} is {app.status} for the robot"
            )
            continue
        tip = kin.solve_down(p, app.q)
        if not tip.ok:
            problems.append(f"{name}: task {tid} ({tname}): task point {where} is {tip.status} for the robot")
    return tuple(problems)


def check_operator_reach(scenario) -> list[str]:
    """One line per task the operator may do but cannot reach from the stance, even leaning fully and stepping as
    far along the edge as the human model allows (the FMU itself is asked: the hand sent to each task point,
    ``posture().reachable`` and ``reach_deficit``). A scenario whose human is a recorded track is not checked."""
    from planner.rules import human_may_do
    from twin.core.components.human import Command, HumanFMU, fmu_path

    op = scenario.operator
    if op.track is not None:
        return []
    cell = scenario.product.cell
    tasks = [t for t in scenario.product.tasks if human_may_do(t)]
    if not tasks:
        return []
    key = (scenario.name, op, cell, tuple((t.id, t.position) for t in tasks))
    if key in _REACH:
        return list(_REACH[key])
    problems: list[str] = []
    params = {"x0": cell.human_start[0], "y0": cell.human_start[1], "z0": cell.human_start[2],
              "sr1": cell.sr1, "sr2": cell.sr2, **op.fmu_parameters(cell)}
    with HumanFMU(fmu_path(), instance_name="reach-check", parameters=params) as fmu:
        start = fmu.get_state()
        for t in tasks:
            fmu.set_state(start)
            fmu.set_inputs(target=t.position, command=Command.STEP_ASIDE)
            fmu.do_step(0.0, 120.0)
            posture = fmu.posture()
            if not posture.reachable:
                x, y, z = t.position
                problems.append(
                    f"{scenario.path}: {t.id}.position: ({x:.3f}, {y:.3f}, {z:.3f}) m is beyond the operator's reach "
                    f"from the stance ({op.stance[0]:.2f}, {op.stance[1]:.2f}) by {posture.reach_deficit:.3f} m, "
                    "even leaning and stepping along the edge (move [human] stance, or make the task robot-only: "
                    "hazardous = true)")
    _REACH[key] = tuple(problems)
    return problems


_REACH: dict[tuple, tuple[str, ...]] = {}
