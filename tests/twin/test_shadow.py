"""The digital shadow (twin.core.shadow): a recorded body track drives the human's ports instead of the FMU.

A run recorded with ``--record-body`` replays bit for bit with its track as the human; a BVH written here lands
where its forward kinematics put it, and the hand's dwell at an ordered target completes the task; bad tracks
are one line each naming the file and the problem.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from cli_lines import one_line as _one_line  # noqa: E402

from twin.cli import main
from twin.core.body import BODY_POINTS  # noqa: E402
from twin.core.config import resolve
from twin.core.orchestrator import Twin
from twin.core.scenario import load
from twin.core.shadow import (
    BODY_COLUMNS,
    OUTPUT_COLUMNS,
    RecordingHuman,
    TrackError,
    TrackHuman,
    joint_key,
    read_bvh,
    read_csv,
)

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "twin" / "scenarios"
# What the two runs must agree on.
SAME = ("makespan_s", "min_separation_m", "min_separation_pair", "protective_stops", "time_in_stop_s", "tasks_done",
        "finished", "end_reason", "violation_counts")


def _with_track(tmp_path: Path, name: str, track: str) -> Path:
    """A copy of a shipped scenario, in ``tmp_path``, whose ``[human]`` table names ``track``."""
    text = (SCENARIOS / f"{name}.toml").read_text()
    text, n = re.subn(r"(?m)^\[human\].*$", f'[human]\ntrack = "{track}"', text, count=1)
    if n == 0:
        text += f'\n[human]\ntrack = "{track}"\n'
    path = tmp_path / f"{name}_shadow.toml"
    path.write_text(text)
    return path


def _assignments(summary: dict) -> list[tuple]:
    return [(a["task"], a["worker"], a["start_s"], a["end_s"], a["outcome"]) for a in summary["assignments"]]


# -- the round trip ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", ["toybox", "product_a"])
def test_a_recorded_run_replays_exactly_with_its_track_as_the_human(tmp_path: Path, scenario: str) -> None:
    track = tmp_path / "body.csv"
    sc, cfg = resolve(scenario, planner="greedy-v1", logging=False, record_body=str(track))
    recorded = Twin(sc, cfg).run()
    assert recorded["finished"]
    header = track.read_text().splitlines()[0].split(",")
    assert header == ["t_s", *BODY_COLUMNS, *OUTPUT_COLUMNS]

    sc2, cfg2 = resolve(_with_track(tmp_path, scenario, "body.csv"), planner="greedy-v1", logging=False)
    assert sc2.operator.track == track
    twin = Twin(sc2, cfg2)
    assert isinstance(twin.human.fmu, TrackHuman)
    replayed = twin.run()
    assert _assignments(replayed) == _assignments(recorded)
    for key in SAME:
        assert replayed[key] == recorded[key], key
    assert twin.human.fmu.inputs_set > 0  # the twin's orders reached the shadow, which did not obey them


def test_record_body_on_the_command_line_and_a_track_injected(tmp_path: Path, capsys) -> None:
    track = tmp_path / "cli.csv"
    rc = main(["run", "-s", "toybox", "-p", "greedy-v1", "--no-log", "-q", "--out", str(tmp_path / "run"),
               "--record-body", str(track)])
    assert rc == 0, capsys.readouterr().err
    import json

    recorded = json.loads((tmp_path / "run" / "summary.json").read_text())
    sc, cfg = resolve("toybox", planner="greedy-v1", logging=False)
    human = TrackHuman(track)
    replayed = Twin(sc, cfg, components={"human": human}).run()
    assert _assignments(replayed) == _assignments(recorded)
    assert replayed["makespan_s"] == recorded["makespan_s"]
    assert replayed["min_separation_m"] == recorded["min_separation_m"]
    assert replayed["protective_stops"] == recorded["protective_stops"]


def test_an_interrupted_run_leaves_its_track_closed_and_readable(tmp_path: Path) -> None:
    track = tmp_path / "cut.csv"
    sc, cfg = resolve("toybox", planner="greedy-v1", logging=False, record_body=str(track))
    twin = Twin(sc, cfg)

    def progress(t: float, estimate: float) -> None:
        if t > 3.0:
            raise KeyboardInterrupt

    summary = twin.run(progress)
    assert summary["interrupted"]
    rows = read_csv(track)  # every row whole: the file was closed
    assert track.read_text().endswith("\n") and rows.t[0] == 0.0 and len(rows) > 1 and rows.t[-1] < 5.0


def test_the_recording_is_bit_exact_and_replays_row_by_row(tmp_path: Path) -> None:
    from twin.core.components.human import HumanFMU, fmu_path

    sc = load("toybox")
    c = sc.product.cell
    params = {"x0": c.human_start[0], "y0": c.human_start[1], "z0": c.human_start[2], "sr1": c.sr1, "sr2": c.sr2,
              **sc.operator.fmu_parameters(c)}
    path = tmp_path / "fmu.csv"
    rec = RecordingHuman(HumanFMU(fmu_path(), parameters=params), path)
    seen = [(rec.outputs(), rec.body())]
    task = sc.product.tasks[0]
    rec.set_inputs(target=task.position, work_time=task.human_time, condition=0, hint=(0.0, 0.0), command=1)
    t, h = 0.0, 0.01
    for n in range(300):
        rec.do_step(t, h)
        t = round((n + 1) * h, 9)
        seen.append((rec.outputs(), rec.body()))
        if n == 150:  # a probe (as pose_for asks): not part of the run, not written
            snap = rec.get_state()
            rec.do_step(t, 50.0)
            rec.set_state(snap)
            rec.release_state(snap)
    rec.terminate()
    rec.terminate()
    track = read_csv(path)
    assert len(track) == 301
    replay = TrackHuman(path)
    for n, (out, body) in enumerate(seen):
        if n:
            replay.do_step(round((n - 1) * h, 9), h)
        assert replay.outputs()[:8] == out[:8] and replay.outputs()[9:] == out[9:]
        assert np.array_equal(replay.body(), body)
    assert replay.outputs().tasks_done == 0 and replay.outputs().state in (1, 2)


# -- BVH ------------------------------------------------------------------------------------------------------
# A small skeleton in centimetres, y up, facing +z (its left is +x); CHANNELS as most exporters write them.
JOINTS = ("Hips", "Spine", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm",
          "RightHand")
SPINE, ARM, FOREARM, HAND, FINGER = 20.0, 28.0, 28.0, 25.0, 8.0  # cm
SHOULDER_UP, SHOULDER_OUT = 28.0, 18.0
ARM_DOWN = 50.0  # deg: the right arm forward, 50 deg below the horizontal


def _bvh_text(frames: list[tuple[tuple[float, float, float], dict[str, tuple[float, float, float]]]],
              names: dict[str, str] | None = None, drop: str | None = None, frame_time: float = 0.1) -> str:
    nm = {j: j for j in JOINTS} | (names or {})
    out = ["HIERARCHY", f"ROOT {nm['Hips']}", "{", "  OFFSET 0 0 0",
           "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]

    def joint(name: str, offset: tuple[float, float, float], depth: int, body: list[str]) -> list[str]:
        pad = "  " * depth
        return [f"{pad}JOINT {nm[name]}", f"{pad}{{", f"{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}",
                f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation", *body, f"{pad}}}"]

    def end(offset: tuple[float, float, float], depth: int) -> list[str]:
        pad = "  " * depth
        return [f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}", f"{pad}}}"]

    def arm(side: str, sign: float) -> list[str]:
        hand = joint(f"{side}Hand", (sign * FOREARM, 0, 0), 4, end((sign * FINGER, 0, 0), 5)) \
            if drop != f"{side}Hand" else end((sign * FOREARM, 0, 0), 4)
        fore = joint(f"{side}ForeArm", (sign * ARM, 0, 0), 3, hand) if drop != f"{side}ForeArm" else hand
        return joint(f"{side}Arm", (sign * SHOULDER_OUT, SHOULDER_UP, 0), 2, fore)

    head = joint("Head", (0, 10, 0), 3, end((0, 15, 0), 4))
    spine = joint("Spine", (0, SPINE, 0), 1, joint("Neck", (0, 30, 0), 2, head) + arm("Left", 1.0) +
                  arm("Right", -1.0))
    out += spine + ["}", "MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time}"]
    by_name = {v: k for k, v in nm.items()}
    order = ["Hips"] + [by_name[line.split()[1]] for line in spine if line.strip().startswith("JOINT ")]
    for root, angles in frames:
        values = [*root]
        for j in order:
            values += list(angles.get(j, (0.0, 0.0, 0.0)))
        out.append(" ".join(f"{v:.6f}" for v in values))
    return "\n".join(out) + "\n"


def _placement(sc) -> dict:
    op, cell = sc.operator, sc.product.cell
    return {"stance": op.stance, "facing": op.facing, "floor_z": cell.table_center[2] - 0.75}


def _to_bvh(p, place) -> np.ndarray:
    """World point -> BVH centimetres (the inverse of the placement with origin 0, yaw 0)."""
    d = np.asarray(p, dtype=float) - (*place["stance"], place["floor_z"])
    f = place["facing"]
    fwd = d[0] * math.cos(f) + d[1] * math.sin(f)
    left = -d[0] * math.sin(f) + d[1] * math.cos(f)
    return np.array([left, d[2], fwd]) * 100.0


def _reach_frames(target_bvh: np.ndarray, n_move: int = 4, n_hold: int = 6):
    """Stand upright, then move the right hand (the end site of RightHand) to ``target_bvh`` and hold it."""
    a = math.radians(ARM_DOWN)
    direction = np.array([0.0, -math.sin(a), math.cos(a)])  # Rz(0) Rx(50) Ry(90) applied to (-1, 0, 0)
    shoulder = np.array([-SHOULDER_OUT, SPINE + SHOULDER_UP, 0.0])
    root_end = target_bvh - shoulder - (ARM + FOREARM + FINGER) * direction
    root0 = np.array([0.0, 100.0, 0.0])
    frames = []
    for i in range(n_move + 1):
        s = i / n_move
        frames.append((tuple(root0 + s * (root_end - root0)), {"RightArm": (0.0, s * ARM_DOWN, s * 90.0)}))
    frames += [frames[-1]] * n_hold
    return frames, root_end, direction


def test_a_bvh_lands_where_its_forward_kinematics_put_it(tmp_path: Path) -> None:
    sc = load("toybox")
    place = _placement(sc)
    task = sc.product.tasks[0]
    frames, root_end, direction = _reach_frames(_to_bvh(task.position, place))
    path = tmp_path / "reach.bvh"
    path.write_text(_bvh_text(frames))
    track = read_bvh(path, **place)
    assert len(track) == len(frames) and track.t[1] == pytest.approx(0.1)
    P = {p: i for i, p in enumerate(BODY_POINTS)}
    # Frame 0, by hand: upright, the pelvis 1 m above the floor at the stance; the left hand's end site 18 + 28 + 28
    # + 8 cm out to the left (+x in the BVH) and 48 cm up; facing -x in the cell, the operator's left is -y.
    sx, sy = place["stance"]
    assert track.body[0, P["pelvis"], :3] == pytest.approx([sx, sy, place["floor_z"] + 1.0])
    assert track.body[0, P["chest"], :3] == pytest.approx([sx, sy, place["floor_z"] + 1.2])
    assert track.body[0, P["left_hand"], :3] == pytest.approx([sx, sy - 0.82, place["floor_z"] + 1.48])
    # The last frame, by hand: the right arm forward and 50 deg down from a root at root_end.
    shoulder = root_end + [-SHOULDER_OUT, SPINE + SHOULDER_UP, 0.0]
    elbow = shoulder + ARM * direction
    f = place["facing"]

    def world(b):
        return [sx + math.cos(f) * b[2] / 100 - math.sin(f) * b[0] / 100,
                sy + math.sin(f) * b[2] / 100 + math.cos(f) * b[0] / 100, place["floor_z"] + b[1] / 100]

    assert track.body[-1, P["right_elbow"], :3] == pytest.approx(world(elbow), abs=1e-6)
    assert track.body[-1, P["right_hand"], :3] == pytest.approx(task.position, abs=1e-6)
    assert np.all(track.body[-1, :, 3:] == 0.0)  # held: the central differences of a still pose
    # velocities: central differences of the positions
    v = (track.body[2, P["right_hand"], :3] - track.body[0, P["right_hand"], :3]) / 0.2
    assert track.body[1, P["right_hand"], 3:] == pytest.approx(v)


def test_a_bvh_hand_dwelling_at_an_ordered_task_completes_it(tmp_path: Path) -> None:
    sc = load("toybox")
    place = _placement(sc)
    task = sc.product.tasks[0]
    frames, _, _ = _reach_frames(_to_bvh(task.position, place))
    path = tmp_path / "reach.bvh"
    path.write_text(_bvh_text(frames))
    human = TrackHuman(path, **place)
    assert human.outputs().state == 1 and human.outputs().tasks_done == 0
    human.set_inputs(target=task.position, work_time=task.human_time, condition=0, hint=(0.0, 0.0), command=1)
    h, done_at, states = 0.01, None, []
    for n in range(1000):
        human.do_step(round(n * h, 9), h)
        out = human.outputs()
        states.append(out.state)
        if out.tasks_done:
            done_at = round((n + 1) * h, 9)
            break
    # The hand arrives with frame 4 (0.4 s) and works there for the task's 6 s.
    assert done_at == pytest.approx(0.4 + task.human_time, abs=1e-9)
    assert states[0] == 1 and states[100] == 2 and states[-1] == 0
    assert out.hand == pytest.approx(task.position, abs=1e-6)
    human.do_step(done_at, 10.0)  # past the track's end: the body holds its last pose, at rest
    assert human.outputs().next_event_s == 1e30 and human.outputs().hand_speed_now == 0.0
    assert not human.body()[:, 3:].any()


def test_a_twin_run_with_a_bvh_operator(tmp_path: Path) -> None:
    """The operator reaches for screw 1, works on it a little longer than its 6 s, then lowers the arm; the plan
    gives screw 1 to the human and the rest to the robot."""
    import json

    sc = load("toybox")
    task = sc.product.tasks[0]
    frames, _, _ = _reach_frames(_to_bvh(task.position, _placement(sc)), n_hold=0)
    frames = frames + [frames[-1]] * 64 + frames[::-1] + [frames[0]] * 2
    (tmp_path / "reach.bvh").write_text(_bvh_text(frames))
    plan = tmp_path / "plan.json"
    sequence = [{"task": t.id, "worker": "human" if t.id == task.id else "robot"} for t in sc.product.tasks]
    plan.write_text(json.dumps({"format": "hrc-twin-plan/1", "sequence": sequence}))
    sc2, cfg = resolve(_with_track(tmp_path, "toybox", "reach.bvh"), plan=plan, logging=False, max_sim_time=300.0)
    summary = Twin(sc2, cfg).run()
    assert not summary["interrupted"]
    assert summary["finished"], summary["end_reason"]
    first = summary["assignments"][0]
    assert (first["task"], first["worker"], first["start_s"], first["outcome"]) == (task.id, "human", 0.0, "done")
    assert first["end_s"] == pytest.approx(0.4 + task.human_time, abs=0.011)  # the dwell, from the hand's arrival


def test_joint_names_of_common_schemes() -> None:
    assert joint_key("mixamorig:LeftForeArm") == ("left", "forearm")
    assert joint_key("mixamorig1:RightHandMiddle1") == ("right", "handmiddle1")
    assert joint_key("lShldr") == ("left", "shldr")
    assert joint_key("upperarm.R") == ("right", "upperarm")
    assert joint_key("LThumb") == ("left", "thumb")
    assert joint_key("Spine1") == (None, "spine1")
    assert joint_key("Hips") == (None, "hips")


def test_a_mixamo_skeleton_maps_like_the_plain_one(tmp_path: Path) -> None:
    sc = load("toybox")
    place = _placement(sc)
    frames, _, _ = _reach_frames(_to_bvh(sc.product.tasks[0].position, place))
    plain, mixamo = tmp_path / "plain.bvh", tmp_path / "mixamo.bvh"
    plain.write_text(_bvh_text(frames))
    mixamo.write_text(_bvh_text(frames, names={j: f"mixamorig:{j}" for j in JOINTS}))
    assert np.array_equal(read_bvh(plain, **place).body, read_bvh(mixamo, **place).body)


# -- bad tracks -------------------------------------------------------------------------------------------------
def _csv(path: Path, header: list[str], rows: list[list[float]]) -> Path:
    path.write_text("\n".join([",".join(header), *(",".join(repr(v) for v in r) for r in rows)]) + "\n")
    return path


def _still_rows(n: int, dt: float = 0.1) -> tuple[list[str], list[list[float]]]:
    header = ["t_s"] + [f"{p}_{c}" for p in BODY_POINTS for c in ("x", "y", "z")]
    rows = [[i * dt] + [1.0 + 0.01 * k for k in range(36)] for i in range(n)]
    return header, rows


def test_a_csv_missing_a_point_is_one_line(tmp_path: Path, capsys) -> None:
    header, rows = _still_rows(3)
    k = header.index("left_elbow_y")
    bad = _csv(tmp_path / "noelbow.csv", header[:k] + header[k + 1:], [r[:k] + r[k + 1:] for r in rows])
    with pytest.raises(TrackError, match=r"noelbow\.csv: no column left_elbow_y \(body point left_elbow\)"):
        TrackHuman(bad)
    line = _one_line(capsys, ["run", "-s", str(_with_track(tmp_path, "toybox", "noelbow.csv")), "--no-log", "-q",
                              "--out", str(tmp_path / "run")])
    assert "noelbow.csv: no column left_elbow_y" in line


def test_a_csv_whose_time_goes_back_is_one_line(tmp_path: Path, capsys) -> None:
    header, rows = _still_rows(4)
    rows[2][0], rows[3][0] = 0.35, 0.3
    bad = _csv(tmp_path / "back.csv", header, rows)
    with pytest.raises(TrackError, match=r"back\.csv: line 5: t_s 0\.3 does not increase"):
        read_csv(bad)
    line = _one_line(capsys, ["run", "-s", str(_with_track(tmp_path, "toybox", "back.csv")), "--no-log", "-q",
                              "--out", str(tmp_path / "run")])
    assert "back.csv: line 5: t_s 0.3 does not increase" in line


def test_a_bvh_without_a_required_joint_is_one_line(tmp_path: Path, capsys) -> None:
    sc = load("toybox")
    frames, _, _ = _reach_frames(_to_bvh(sc.product.tasks[0].position, _placement(sc)))
    bad = tmp_path / "noforearm.bvh"
    bad.write_text(_bvh_text(frames, drop="RightForeArm"))
    with pytest.raises(TrackError, match=r"noforearm\.bvh: no joint for body point right_elbow"):
        read_bvh(bad)
    line = _one_line(capsys, ["run", "-s", str(_with_track(tmp_path, "toybox", "noforearm.bvh")), "--no-log", "-q",
                              "--out", str(tmp_path / "run")])
    assert "noforearm.bvh: no joint for body point right_elbow" in line


@pytest.mark.parametrize(("text", "problem"), [
    ("", "empty"),
    ("t_s,pelvis_x\n0,1\n", "no column pelvis_y"),
    ("t_s,bogus\n", "unknown column 'bogus'"),
])
def test_other_bad_csvs(tmp_path: Path, text: str, problem: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(TrackError, match=re.escape(problem)):
        read_csv(p)


def test_velocity_columns_come_all_three_or_none(tmp_path: Path) -> None:
    header, rows = _still_rows(3)
    p = _csv(tmp_path / "v.csv", header + ["head_vx"], [r + [0.0] for r in rows])
    with pytest.raises(TrackError, match="head_vx without head_vy"):
        read_csv(p)
    p = _csv(tmp_path / "nan.csv", header, [rows[0], rows[1][:-1] + [float("nan")]])
    with pytest.raises(TrackError, match=r"line 3: right_hand_z: not a finite number"):
        read_csv(p)
