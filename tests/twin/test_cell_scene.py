"""The MuJoCo cell: one URDF with Pinocchio, layout, run-time changes, export."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.core.cell.description import HOME_Q, JOINT_NAMES, LINK_NAMES, TOOL_TIP_OFFSET
from twin.core.cell.kinematics import Kinematics
from twin.core.cell.scene import TIMESTEP, Cell
from twin.core.scenario import load


@pytest.fixture(scope="module")
def toybox():
    return load("toybox").product


@pytest.fixture()
def cell(toybox):
    return Cell(toybox)


def test_mujoco_and_pinocchio_agree_on_the_tcp(cell, toybox):
    kin = Kinematics(toybox.cell.robot_base)
    rng = np.random.default_rng(7)
    lo = kin.urdf_ranges[:, 0]
    hi = kin.urdf_ranges[:, 1]
    worst = 0.0
    for q in rng.uniform(lo, hi, size=(1000, 6)):
        cell.data.qpos[cell._qadr] = q
        mujoco.mj_kinematics(cell.model, cell.data)
        worst = max(worst, float(np.linalg.norm(cell.tcp_position() - kin.tcp_position(q))))
    assert worst < 1e-6


def test_tool_tip_is_the_stated_offset_from_the_flange(cell):
    flange = cell.data.xpos[cell._links["tool0"]]
    axis = cell.data.xmat[cell._links["tool0"]].reshape(3, 3)[:, 2]
    assert np.allclose(cell.tcp_position(), flange + TOOL_TIP_OFFSET * axis, atol=1e-12)


def test_layout_follows_the_cell_spec(cell, toybox):
    m, d = cell.model, cell.data
    spec = toybox.cell
    assert m.opt.timestep == TIMESTEP == 0.002
    table = m.geom("table").id
    assert d.geom_xpos[table][2] + m.geom_size[table][2] == pytest.approx(spec.table_center[2])
    assert np.allclose(d.xpos[cell._links["base_link"]], spec.robot_base)
    for task in toybox.tasks:
        assert np.allclose(d.site_xpos[m.site(f"task_{task.id}").id], task.position)
        # The screw head's top is the task point.
        g = m.geom(f"task_{task.id}").id
        assert d.geom_xpos[g][2] + m.geom_size[g][1] == pytest.approx(task.position[2])
    assert np.allclose(cell.hand_position(), spec.human_start)
    assert [m.actuator(i).name for i in range(6)] == [f"pos_{n}" for n in JOINT_NAMES]


def test_home_keyframe_is_clear_of_the_table_and_holds_under_gravity(cell, toybox):
    assert np.allclose(cell.joint_positions(), HOME_Q)
    assert cell.tcp_position()[2] > toybox.cell.table_center[2] + 0.2
    assert np.allclose(cell.tcp_axis(), [0, 0, -1], atol=2e-3)
    cell.step(1500)  # 3 s
    assert cell.contacts() == []
    # Gravity compensation: no sag at rest.
    assert np.max(np.abs(cell.joint_positions() - np.array(HOME_Q))) < 1e-6
    assert cell.time == pytest.approx(3.0)


def test_without_gravity_compensation_the_arm_would_sag(toybox):
    """The check above can fail: switch the compensation off and the arm sags."""
    cell = Cell(toybox)
    cell.model.body_gravcomp[:] = 0.0
    cell.step(1500)
    assert np.max(np.abs(cell.joint_positions() - np.array(HOME_Q))) > 1e-3


def test_removed_task_leaves_the_fixture_and_state_round_trips(cell, toybox):
    before = cell.get_state()
    cell.remove_task("3")
    assert cell.is_removed("3")
    assert np.linalg.norm(cell.task_position("3") - np.array(toybox.task("3").position)) > 0.2
    assert cell.model.geom_rgba[cell.model.geom("task_3").id][3] < 1.0
    after = cell.get_state()
    cell.set_state(before)
    assert not cell.is_removed("3")
    assert np.allclose(cell.task_position("3"), toybox.task("3").position)
    cell.set_state(after)
    assert cell.is_removed("3")
    with pytest.raises(KeyError):
        cell.remove_task("nope")


def test_state_snapshot_replays_identically(cell):
    cell.set_joint_targets(np.array(HOME_Q) + 0.05)
    cell.step(100)
    snap = cell.get_state()
    cell.step(200)
    q1 = cell.joint_positions()
    cell.set_state(snap)
    assert cell.steps == 100
    cell.step(200)
    assert np.array_equal(cell.joint_positions(), q1)


def test_hand_and_safety_range_change_at_run_time(cell):
    cell.set_hand(np.array([0.7, 0.1, 0.2]), radius=0.25)
    cell.step(1)
    assert np.allclose(cell.data.xpos[cell.model.body("hand").id], [0.7, 0.1, 0.2])
    assert cell.safety_radius() == 0.25
    # The hand is visual only: parked on the tool it makes no contact.
    cell.set_hand(cell.tcp_position(), radius=0.3)
    cell.step(1)
    assert cell.contacts() == []


def test_contacts_report_real_collisions_but_not_the_tool_on_its_target(cell, toybox):
    kin = Kinematics(toybox.cell.robot_base)
    task = toybox.task("2")
    # Tip 2 mm into the screw head.
    r = kin.solve_down(np.array(task.position) - [0, 0, 0.002], cell.joint_positions())
    assert r.ok
    cell.set_joint_positions(r.q)
    mujoco.mj_forward(cell.model, cell.data)
    pairs = {(c.geom1, c.geom2) for c in cell.contacts(target="none")}
    assert ("task_2", "ur5/tool_bit") in pairs
    assert cell.contacts(target="2") == []


def test_link_poses_cover_the_arm(cell):
    poses = cell.link_poses()
    assert list(poses) == list(LINK_NAMES)
    for pos, quat in poses.values():
        assert pos.shape == (3,) and np.isclose(np.linalg.norm(quat), 1.0)


def test_saved_mjcf_is_portable(cell, tmp_path):
    out = cell.save_mjcf(tmp_path / "cell" / "cell.xml")
    text = out.read_text()
    assert "site-packages" not in text and 'file="meshes/' in text
    assert sorted(p.name for p in (out.parent / "meshes").iterdir())
    moved = tmp_path / "elsewhere"
    (out.parent).rename(moved)
    model = mujoco.MjModel.from_xml_path(str(moved / "cell.xml"))
    assert model.nbody == cell.model.nbody and model.nu == cell.model.nu


@pytest.mark.parametrize("name", ["toybox", "hdd"])
def test_the_arm_starts_at_the_scenarios_robot_start(name):
    """The twin's first TCP is where the planners and the evaluator believe the robot starts."""
    product = load(name).product
    cell = Cell(product)
    assert np.linalg.norm(cell.tcp_position() - np.array(product.cell.robot_start)) < 1e-3
    assert cell.contacts() == []
