"""The operator as a body in the cell: MuJoCo's whole-body distance against an independent capsule computation,
the robot's capsules against its meshes, the monitor on a case where the hand-to-tool check let the robot move,
step-asides that keep the body clear, the [human] table, and the recorded geometry."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from twin.core import body as bodymod
from twin.core.cell.kinematics import Kinematics
from twin.core.cell.proximity import bounding_capsule, read_stl, robot_capsules
from twin.core.cell.scene import Cell
from twin.core.config import resolve
from twin.core.orchestrator import Twin
from twin.core.scenario import ScenarioError, from_dict, load


def _segment_distance(p0, p1, q0, q1, n=2001):
    """Brute force: the closest pair of points sampled densely along both segments, refined around the best
    sample pair by a second, finer sampling (an oracle that shares no code with the twin)."""
    s = np.linspace(0.0, 1.0, n)
    a = p0 + s[:, None] * (p1 - p0)
    b = q0 + s[:, None] * (q1 - q0)
    # Distance from each sample of a to the segment q exactly (point-segment), then the minimum over a.
    d = q1 - q0
    den = float(d @ d)
    t = np.clip(((a - q0) @ d) / den, 0.0, 1.0) if den > 1e-18 else np.zeros(n)
    near = q0 + t[:, None] * d
    da = np.linalg.norm(a - near, axis=1)
    e = p1 - p0
    den2 = float(e @ e)
    t2 = np.clip(((b - p0) @ e) / den2, 0.0, 1.0) if den2 > 1e-18 else np.zeros(n)
    near2 = p0 + t2[:, None] * e
    db = np.linalg.norm(b - near2, axis=1)
    return float(min(da.min(), db.min()))


def _random_body(rng, centre):
    """Twelve points around ``centre`` with segment lengths of an adult, in a random pose."""
    b = np.zeros((12, 6))
    pelvis = centre + rng.uniform(-0.2, 0.2, 3) * (1, 1, 0.2)
    b[0, :3] = pelvis
    up = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 1.0])
    up /= np.linalg.norm(up)
    b[1, :3] = pelvis + 0.33 * up
    b[2, :3] = pelvis + 0.50 * up
    b[3, :3] = b[2, :3] + 0.2 * up
    side = np.cross(up, rng.normal(size=3))
    side /= np.linalg.norm(side)
    for k, sign in ((4, 1), (5, -1)):
        b[k, :3] = b[2, :3] + sign * 0.227 * side
    for (sh, el, wr, ha) in ((4, 6, 8, 10), (5, 7, 9, 11)):
        prev = b[sh, :3]
        for idx, length in ((el, 0.33), (wr, 0.26), (ha, 0.19)):
            u = rng.normal(size=3)
            b[idx, :3] = prev + length * u / np.linalg.norm(u)
            prev = b[idx, :3]
    return b


def test_whole_body_distance_matches_an_independent_capsule_computation() -> None:
    """MuJoCo's minimum over every (body capsule, robot capsule) pair equals a brute-force capsule distance with
    the robot posed by Pinocchio (not MuJoCo), within 1 mm, on random arm and body poses; the pair agrees."""
    sc = load("toybox")
    cell = Cell(sc.product)
    kin = Kinematics(sc.product.cell.robot_base)
    prox = cell.proximity
    radii = bodymod.radii(1.75)
    prox.set_radii(radii)
    rng = np.random.default_rng(7)
    lo, hi = kin.ranges[:, 0], kin.ranges[:, 1]
    checked = 0
    for _ in range(60):
        q = rng.uniform(lo, hi)
        cell.set_joint_positions(q)
        body = _random_body(rng, np.array([rng.uniform(0.2, 1.0), rng.uniform(-0.5, 0.5), 0.3]))
        cell.set_body(body, body[11, :3])
        got = prox.closest()
        ra, rb, rr = kin.capsules(q[None, :])
        best, pair = math.inf, None
        for i, cap in enumerate(bodymod.CAPSULES):
            pa, pb = body[bodymod.POINT_INDEX[cap.a], :3], body[bodymod.POINT_INDEX[cap.b], :3]
            for j, rc in enumerate(robot_capsules()):
                d = _segment_distance(pa, pb, ra[0, j], rb[0, j]) - radii[i] - rr[j]
                if d < best:
                    best, pair = d, (cap.name, rc.link)
        assert got.distance == pytest.approx(best, abs=1e-3)
        if abs(got.distance - best) < 1e-4:
            checked += 1
            assert (got.human_part, got.robot_link) == pair or got.distance == pytest.approx(best, abs=1e-6)
        # The two surface points are where the distance says, each on its own capsule's surface.
        assert np.linalg.norm(got.p_robot - got.p_human) == pytest.approx(abs(got.distance), abs=1e-6)
    assert checked > 40


def test_the_robot_capsules_hold_their_collision_meshes() -> None:
    """Every vertex of each UR5 link's collision mesh lies inside that link's capsule (conservative)."""
    from twin.core.cell.description import MESH_DIR
    from twin.core.cell.proximity import MESH_OF_LINK

    for cap in robot_capsules():
        if cap.link not in MESH_OF_LINK:
            continue
        v = read_stl(MESH_DIR / f"{MESH_OF_LINK[cap.link]}.stl")
        a, b = np.array(cap.a), np.array(cap.b)
        d = b - a
        t = np.clip(((v - a) @ d) / max(float(d @ d), 1e-18), 0.0, 1.0)
        dist = np.linalg.norm(v - (a + t[:, None] * d), axis=1)
        assert dist.max() <= cap.radius + 1e-9, cap.link
        # ... and it is tight: some vertex touches it.
        assert dist.max() > cap.radius - 2e-3, cap.link


def test_bounding_capsule_of_a_known_cylinder() -> None:
    """Points of a cylinder of radius 0.05 and length 0.4 along z: radius 0.05, ends 0.05 in from the faces."""
    ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.stack([0.05 * np.cos(ang), 0.05 * np.sin(ang)], axis=1)
    pts = np.vstack([np.column_stack([ring, np.full(64, z)]) for z in (0.0, 0.4)])
    a, b, r = bounding_capsule(pts)
    assert r == pytest.approx(0.05, abs=1e-9)
    assert sorted([a[2], b[2]]) == pytest.approx([0.0, 0.4], abs=1e-9)


@pytest.fixture(scope="module")
def case2():
    """stackelberg_case2 with greedy-v1: the robot goes to S2 on the operator's side while the hand works at S3
    on the robot's side (the case where the hand-to-tool check let the robot's arm reach the operator)."""
    sc, cfg = resolve("stackelberg_case2", planner="greedy-v1", logging=False)
    twin = Twin(sc, cfg)
    return twin.run()


def test_the_monitor_stops_the_arm_for_the_body_where_the_hand_to_tool_check_let_it_move(case2) -> None:
    s = case2
    assert s["finished"], s["end_reason"]
    assert s["interpenetration_s"] == 0.0
    assert s["protective_stops"] >= 1
    # The closest pair over the run is a body part against a link other than the tool tip, and the hand was
    # much farther from the tool than from the robot's nearest link.
    part, link = s["min_separation_pair"]
    assert part in {c.name for c in bodymod.CAPSULES}
    assert s["min_separation_hand_m"] > s["min_separation_m"] + 0.05


def test_the_stop_names_the_pair_and_the_hand_to_tool_figure_would_not_have_stopped() -> None:
    """At the protective stop of case 2 the hand is farther from the tool than the stop distance the old check
    used (hand to tool against S_p): only the whole-body check stops the robot there."""
    from twin.core.components.safety import SafetyMonitor

    sc, cfg = resolve("stackelberg_case2", planner="greedy-v1", logging=False)
    twin = Twin(sc, cfg)
    seen = []
    original = twin._safety

    def spy(t1):
        status = original(t1)
        if status.stop_started:
            hand_sep = math.dist(twin.human.hand, tuple(twin.robot.tcp_sample))
            seen.append((status, hand_sep, twin.safety.separation))
        return status

    twin._safety = spy
    twin.run()
    assert seen
    status, hand_sep, sep = seen[0]
    assert status.robot_link != "tool_bit" and status.human_part
    old = SafetyMonitor(twin.safety.monitor.config)
    # The hand-to-tool check: the hand's distance to the tool tip against S_p at the tool's speed.
    old_stop = max(old.protective_distance(sep.v_h, sep.v_r), sc.product.cell.sr1 + old.config.uncertainty)
    assert hand_sep > old_stop


@pytest.mark.parametrize("planner", ["greedy-v1", "rhc-v1"])
@pytest.mark.parametrize("scenario", ["toybox", "hdd", "product_c", "stackelberg_case2", "cover16", "control_box"])
def test_no_interpenetration_while_the_robot_moves(scenario, planner) -> None:
    sc, cfg = resolve(scenario, planner=planner, logging=False)
    s = Twin(sc, cfg).run()
    assert s["interpenetration_s"] == 0.0, (scenario, planner, s["min_separation_m"], s["min_separation_pair"])
    assert not [v for v in s["violations"] if v["kind"] == "contact"]


def test_step_aside_points_keep_the_whole_body_clear(tmp_path) -> None:
    """Over generated products of every family: wherever the operator is sent aside for a robot task, the body the
    FMU poses there is clear of the robot's remaining swept path, reachable, and out of the base column."""
    from twin.apps.generate import FAMILIES, generate
    from twin.core.components.liveness import Liveness

    checked = 0
    for family in FAMILIES:
        path = tmp_path / f"{family}.toml"
        path.write_text(generate(family, 10, 1))
        sc, cfg = resolve(str(path), planner="greedy-v1", logging=False)
        twin = Twin(sc, cfg)
        asides = []
        original = twin.liveness.aside_target

        def spy(attempt=None, *, lv=twin.liveness, orig=original, out=asides):
            target = orig(attempt)
            if target is not None:
                a = lv.u.tasks().active["robot"]
                out.append((target, lv.swept_path(a.task.id, fresh=attempt is not None), lv.u.clearances()))
            return target

        twin.liveness.aside_target = spy
        twin.run()
        for (point, _k, _clear, _tool), path_, (clear_body, _clear_hand) in asides:
            # Re-pose with a fresh FMU at the same parameters: the body with the hand at the aside point.
            from twin.core.components.human import HumanFMU, fmu_path

            c = sc.product.cell
            params = {"x0": c.human_start[0], "y0": c.human_start[1], "z0": c.human_start[2],
                      **sc.operator.fmu_parameters(c)}
            with HumanFMU(fmu_path(), parameters=params) as fmu:
                fmu.set_inputs(target=point, command=3)
                fmu.do_step(0.0, 120.0)
                body, posture = fmu.body(), fmu.posture()
            assert posture.reachable
            gap = path_.clearance(body, twin.cell.proximity.radii)[0]
            assert gap >= clear_body, (family, point, gap, clear_body)
            assert np.hypot(body[:, 0], body[:, 1]).min() >= Liveness.BASE_COLUMN
            checked += 1
    assert checked >= 1


def test_the_human_table_defaults_and_refusals(tmp_path) -> None:
    sc = load("toybox")
    op = sc.operator
    assert op.stance[0] == pytest.approx(1.15) and op.facing == pytest.approx(math.pi)
    assert op.stature == 1.75 and op.handedness == "right" and op.reach == "fitts"
    base = {"product": {"name": "p"}, "cell": {"product_pose": [0, 0, 0, 0]},
            "task": [{"id": "1", "name": "a", "kind": "screw", "position": [0.7, 0.0, 0.0], "human_time": 5.0,
                      "robot_time": 2.0}]}
    ok = from_dict({**base, "human": {"percentile": 5, "population": "female", "handedness": "left"}})
    assert ok.operator.stature == pytest.approx(1.6285 - 1.6449 * 0.0640, abs=1e-3)
    assert ok.operator.handedness_index == 1
    for human, field in (({"stature": 3.0}, "stature"), ({"handedness": "both"}, "handedness"),
                         ({"stance": [1, 2, 3]}, "stance"), ({"reach": "fast"}, "reach"),
                         ({"track": "nope.csv"}, "track"), ({"eyes": 2}, "eyes")):
        with pytest.raises(ScenarioError, match=rf"human\.{field}"):
            from_dict({**base, "human": human}, label="x.toml", path=tmp_path / "x.toml")


def test_validate_refuses_a_human_task_out_of_reach(tmp_path) -> None:
    import subprocess
    import sys

    f = tmp_path / "far.toml"
    f.write_text('[product]\nname = "far"\n[cell]\nproduct_pose = [0.0, 0.0, 0.0, 0.0]\n'
                 '[[task]]\nid = "1"\nname = "by the robot"\nkind = "screw"\nposition = [0.08, 0.3, 0.0]\n'
                 'human_time = 5.0\nrobot_time = 2.0\n')
    r = subprocess.run([sys.executable, "-m", "twin.cli", "validate", str(f)], capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "1.position" in lines[0] and "beyond the operator's reach" in lines[0]
    assert "Traceback" not in r.stderr


def test_the_log_carries_the_body_geometry(tmp_path) -> None:
    """The MCAP metadata human_body lists every capsule between /tf frames that exist; rebuilding the body from
    /tf and the robot from its capsules gives the /kpi whole-body separation back."""
    from mcap.reader import make_reader

    from twin.review.log import read_run

    sc, cfg = resolve("stackelberg_case2", planner="greedy-v1", rerun=False)
    out = tmp_path / "run"
    Twin(sc, cfg, out_dir=out).run()
    with open(out / "run.mcap", "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    caps = json.loads(meta["human_body"]["capsules"])
    assert [c["name"] for c in caps] == [c.name for c in bodymod.CAPSULES]
    assert all(c["radius"] > 0 and c["a"].startswith("human/") for c in caps)
    robot = json.loads(meta["human_body"]["robot_capsules"])
    log = read_run(out, with_geometry=True)
    frames = log.tf[len(log.tf) // 2].frames
    for c in caps:
        assert c["a"] in frames and c["b"] in frames
    # Recompute the separation of one /tf sample from the log alone and compare with the /kpi sample at its time.
    sample = log.tf[len(log.tf) // 2]
    tf = sample.frames
    k = int(np.argmin(np.abs(log.kpi["t_s"] - sample.t)))
    assert abs(log.kpi["t_s"][k] - sample.t) < 1e-9
    best = math.inf
    for c in caps:
        pa, pb = np.array(tf[c["a"]]), np.array(tf[c["b"]])
        for rc in robot:
            pos, rot = _frame_pose(sample, rc["frame"])
            ra, rb = pos + rot @ np.array(rc["a"]), pos + rot @ np.array(rc["b"])
            best = min(best, _segment_distance(pa, pb, ra, rb) - c["radius"] - rc["radius"])
    assert best == pytest.approx(log.kpi["separation_m"][k], abs=2e-3)


def _frame_pose(sample, name):
    pos = sample.frames[name]
    w, x, y, z = sample.rotations[name]
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return np.array(pos), rot
