"""A second human source, the digital shadow: a recorded body track drives the human's ports instead of the FMU.

:class:`TrackHuman` offers the human-motion FMU adapter's interface (``twin.core.components.human.HumanFMU``:
``set_inputs``, ``do_step``, ``outputs``, ``outputs_dict``, ``body``, ``terminate``, ``input_version``), so the
twin's ``human`` component, its safety monitor, its recorder and its planners see a recorded operator exactly
as they see the model. A scenario names the track in its ``[human]`` table (``track = "shadow.csv"``, relative
to the scenario file); ``twin run --record-body FILE.csv`` writes one from any run (:class:`RecordingHuman`).

CSV tracks
----------
One header row, then one row per sample; comma-separated, every value a number::

    t_s, pelvis_x, pelvis_y, pelvis_z, chest_x, ..., right_hand_z    (required)
    pelvis_vx, pelvis_vy, pelvis_vz, ...                             (optional, per point: all three or none)
    hand_x, hand_y, hand_z, hand_speed_now, safety_range,            (optional: the FMU's own outputs,
    standby_x, standby_y, standby_z, next_event_s, state, tasks_done,  any subset)
    standby_direction, standby_intended, standby_count, standby_offscript, standby_rule

``t_s`` is simulated time (s) and strictly increases. The body points are ``twin.core.body.BODY_POINTS`` (pelvis,
chest, neck, head, left/right shoulder, elbow, wrist, hand), in the cell's world frame: metres, z up. Columns
may come in any order; an unknown column, a missing position column, a point with only some of its velocity
columns, a value that is not a finite number, or an integer output (``state``, ``tasks_done``,
``standby_*`` but ``standby_x/y/z``) that is not an integer is refused with one line naming the file, the line
and the column. A point without velocity columns gets them by central differences of its positions,
``v_i = (p_{i+1} - p_{i-1}) / (t_{i+1} - t_{i-1})``, one-sided at the first and the last row (a one-row track
is at rest). A track written by :class:`RecordingHuman` carries every column with ``repr``-exact floats, so
that its replay is bit for bit the recorded run.

BVH tracks
----------
Read with ``pybvh`` (PyPI ``pybvh``, MIT, pinned in pyproject.toml and constraints.txt). Of the BVH readers on
the package index it is the maintained one that fits: regular releases, a parser that reports the file and
line of a malformed hierarchy, forward kinematics of every joint and end site for all frames at once
(``Bvh.node_positions``), and no dependencies beyond numpy and matplotlib, which the project has already.
``bvhio`` pins exact versions of two further packages (``PyGLM``, a compiled extension, and
``spatial-transform``), ``bvhtools`` pulls in ``raylib`` for its viewer, ``bvh`` has had no release since 2017
and gives channel values, not positions, and ``pymo`` on the index is an unrelated MongoDB package.

*Joints to body points.* Joint names are compared without a namespace prefix (``mixamorig:``,
``mixamorig1:``, any ``name:``), case, separators and a side token (``Left``/``Right``, ``L``/``R``, as a
prefix or a suffix: ``LeftArm``, ``lShldr``, ``upperarm.L``, ``hand_r``). The first joint found in each list:

=================  ===========================================================================================
point              joints (side-less name parts)
=================  ===========================================================================================
pelvis             Hips, Pelvis, Hip; else the hierarchy's ROOT
chest              Chest, Spine1, Spine2, Spine, UpperChest, Thorax
neck               Neck, Neck1
head               Head
<side>_shoulder    <Side>Arm, <Side>UpperArm, <side>Shldr, <Side>Humerus, <Side>Shoulder (the arm's own joint
                   before the clavicle's, when a skeleton has both, as Mixamo's and CMU's do)
<side>_elbow       <Side>ForeArm, <Side>LowerArm, <Side>Elbow
<side>_wrist       <Side>Wrist, <Side>Hand
<side>_hand        under the wrist joint: <Side>Hand (when the wrist is a Wrist), else a child joint whose name
                   holds Middle, Index, Finger or Palm in that order (Mixamo's LeftHandMiddle1, CMU's
                   LeftFingerBase), else the wrist's End Site, else its first child joint that is no thumb
=================  ===========================================================================================

A point with no joint is refused with one line naming the file, the point and the joints the file has.
The BVH's Head joint sits at the skull's base, a little below the FMU's head centre; the head capsule's
radius covers the difference.

*Units, axes, placement.* The BVH is y-up with the skeleton facing +z (its left is +x), as Mixamo, CMU and
most exporters write it (``up="z"``: z-up facing +y, left -x). Its floor is up = 0. ``scale`` is metres per
BVH unit; by default it is told from the rest pose's pelvis-to-head length L: metres when L lies in
[0.25, 1.0], centimetres when L / 100 does, else L is fitted to the FMU's proportions of the operator's stature
(0.406 H, Winter 2009: hip joint at 0.530 H, head centre at 0.936 H). ``origin`` (BVH units; default: the
root's floor point in the first frame) is placed at the scenario's ``[human] stance`` on the floor
(``floor_z``, the table top less 0.75 m), and the skeleton's forward at ``facing``, turned by a further
``yaw`` (rad, counter-clockwise from above). Frame i is at ``t = i * frame_time`` (the BVH's Frame Time, which
the reader snaps to an exact 1/N within 0.01 %: 0.033333 reads as 1/30).
Velocities are the central differences above.

Playback
--------
*Sample and hold.* ``do_step(t, h)`` advances to ``t + h`` and takes the last row with ``t_s <= t + h`` (up
to the FMU's own tolerance, 1e-9 relative); before the first row the first row holds, and after the last
row (a step ending later than its ``t_s``) the body holds the last pose at rest: velocities and
``hand_speed_now`` 0. A step that
does not start where the last one ended is refused, as the FMU refuses it.

*Inputs.* ``set_inputs`` takes the FMU's input names (and the ``target``/``robot``/``hint`` shorthands),
bumps ``input_version`` and counts them (``inputs_set``), but the recording does not obey them: the body
goes where it was recorded going.

*Outputs.* A column of the track is used verbatim. Those the track lacks are what a digital shadow infers
from perception:

- ``hand_x/y/z``: the working hand (``right_hand``, or ``left_hand`` for a left-handed operator);
  ``hand_speed_now``: the working hand's speed, from its velocity.
- ``tasks_done``: a task ordered with command 1 (a new order when the command becomes 1 or the target
  changes under it, as the FMU's rising edge) counts as done once the working hand has dwelt within
  ``dwell_radius`` (0.03 m) of its target for its ``work_time``, without a break, counted from the order or
  from the first row within the radius after it, whichever is later; every row a step passes over is
  looked at. Another command (0, 2, 3) cancels the order.
- ``state``: 2 while the hand dwells at an ordered target, 1 while it moves (faster than ``still_speed``,
  0.01 m/s), 0 otherwise.
- ``next_event_s``: the next row's time while the track has one (the track moves), else 1e30 (the body
  holds its last pose), and never after the end of a dwell in progress. A track's own ``next_event_s`` is
  used while a next row exists, never later than that row's time, so that a master that skips a resting
  hand's steps still meets every row of the track, whatever it orders.
- ``safety_range``: the value given (the cell's SR1 in a scenario); ``standby_x/y/z``: where the working
  hand is (a shadow sees no intention); ``standby_direction``, ``_intended``, ``_count``, ``_offscript``,
  ``_rule``: 0.

Recording
---------
:class:`RecordingHuman` wraps any human with these ports and writes a CSV row after every ``do_step`` and
once at the start (the outputs after initialisation): ``t_s``, every body point's position and velocity and
every FMU output, floats as ``repr`` writes them. A step's row is ``t + h``; a step of zero length writes
none. The steps of a probe that snapshots the FMU and restores it (``get_state`` ... ``set_state``, as the
step-aside planner asks how the operator would stand) are not part of the run and are not written. The file
is closed by ``terminate()``, which the twin calls however the run ends, an interrupt included.
"""

from __future__ import annotations

import csv
import math
import re
from bisect import bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrc_errors import UserError
from twin.core.body import BODY_POINTS
from twin.core.components.human import INPUT_NAMES, HumanOutputs

__all__ = ["BODY_COLUMNS", "OUTPUT_COLUMNS", "RecordingHuman", "Track", "TrackError", "TrackHuman",
           "read_bvh", "read_csv", "read_track", "scenario_human"]


class TrackError(UserError):
    """A body track that cannot be played: one line naming the file and the problem."""


POSITION_COLUMNS = tuple(f"{p}_{c}" for p in BODY_POINTS for c in ("x", "y", "z"))
VELOCITY_COLUMNS = tuple(f"{p}_{c}" for p in BODY_POINTS for c in ("vx", "vy", "vz"))
BODY_COLUMNS = tuple(f"{p}_{c}" for p in BODY_POINTS for c in ("x", "y", "z", "vx", "vy", "vz"))
OUTPUT_COLUMNS = HumanOutputs._fields
INTEGER_OUTPUTS = ("state", "tasks_done", "standby_direction", "standby_intended", "standby_count",
                   "standby_offscript", "standby_rule")
KNOWN_COLUMNS = frozenset(("t_s", *BODY_COLUMNS, *OUTPUT_COLUMNS))
_VECTOR_INPUTS = {"target": ("target_x", "target_y", "target_z"), "robot": ("robot_x", "robot_y", "robot_z"),
                  "hint": ("hint_x", "hint_y")}
NO_EVENT = 1e30
DWELL_RADIUS = 0.03  # m
STILL_SPEED = 0.01  # m/s
# The FMU's proportions (fmus/README.md, after Winter 2009): hip joint at 0.530 H, head centre at 0.936 H.
PELVIS_TO_HEAD = 0.936 - 0.530
FLOOR_BELOW_TOP = 0.75  # m, twin.core.operator.FLOOR_BELOW_TOP


def _tol(t: float) -> float:
    """The FMU's tolerance on communication points (fmi2DoStep)."""
    return 1e-9 * max(1.0, abs(t))


@dataclass(frozen=True)
class Track:
    """A body track: sample times ``t`` (n,), the body ``body`` (n, 12, 6: x, y, z, vx, vy, vz of each of
    ``BODY_POINTS``, world frame) and the FMU outputs it carries, column by column."""

    path: Path
    t: np.ndarray
    body: np.ndarray
    outputs: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)


def central_differences(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Velocities of positions ``p`` (n, ...) sampled at ``t`` (n,): central differences, one-sided at the ends."""
    v = np.zeros_like(p, dtype=float)
    n = len(t)
    if n < 2:
        return v
    shape = (-1,) + (1,) * (p.ndim - 1)
    v[1:-1] = (p[2:] - p[:-2]) / (t[2:] - t[:-2]).reshape(shape)
    v[0] = (p[1] - p[0]) / (t[1] - t[0])
    v[-1] = (p[-1] - p[-2]) / (t[-1] - t[-2])
    return v


# -- CSV ----------------------------------------------------------------------------------------------------
def read_csv(path: str | Path) -> Track:
    """A CSV track (the module's format); :class:`TrackError` with one line for anything it cannot play."""
    path = Path(path)
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise TrackError(f"{path}: cannot read the track: {exc}") from None
    while rows and not any(c.strip() for c in rows[0]):
        rows.pop(0)
    if not rows:
        raise TrackError(f"{path}: empty: expected a header row (t_s and the body points' x, y, z columns)")
    header = [c.strip() for c in rows[0]]
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise TrackError(f"{path}: column {name!r} appears twice")
        if name not in KNOWN_COLUMNS:
            raise TrackError(f"{path}: unknown column {name!r} (expected t_s, <point>_x/_y/_z, <point>_vx/_vy/_vz "
                             f"for the points {', '.join(BODY_POINTS)}, and the FMU's outputs)")
        seen.add(name)
    for name in ("t_s", *POSITION_COLUMNS):
        if name not in seen:
            point = name.rsplit("_", 1)[0]
            what = "the sample times" if name == "t_s" else f"body point {point}"
            raise TrackError(f"{path}: no column {name} ({what})")
    for p in BODY_POINTS:
        have = [c for c in ("vx", "vy", "vz") if f"{p}_{c}" in seen]
        if have and len(have) < 3:
            missing = next(c for c in ("vx", "vy", "vz") if c not in have)
            raise TrackError(f"{path}: column {p}_{have[0]} without {p}_{missing} (give all three velocities of a "
                             "point, or none)")
    col = {name: i for i, name in enumerate(header)}
    data: list[list[float]] = []
    times: list[float] = []
    t_col = col["t_s"]
    for lineno, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise TrackError(f"{path}: line {lineno}: {len(row)} values for {len(header)} columns")
        values = []
        for name, cell in zip(header, row, strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise TrackError(f"{path}: line {lineno}: {name}: not a number: {cell.strip()!r}") from None
            if not math.isfinite(v):
                raise TrackError(f"{path}: line {lineno}: {name}: not a finite number: {cell.strip()!r}")
            if name in INTEGER_OUTPUTS and v != int(v):
                raise TrackError(f"{path}: line {lineno}: {name}: expected an integer, got {cell.strip()!r}")
            values.append(v)
        t = values[t_col]
        if times and not t > times[-1]:
            raise TrackError(f"{path}: line {lineno}: t_s {row[t_col].strip()} does not increase "
                             f"(the row before is at {times[-1]!r} s)")
        times.append(t)
        data.append(values)
    if not data:
        raise TrackError(f"{path}: no rows after the header")
    arr = np.asarray(data, dtype=float)
    t_arr = arr[:, t_col].copy()
    body = np.zeros((len(t_arr), len(BODY_POINTS), 6))
    for i, p in enumerate(BODY_POINTS):
        for j, c in enumerate(("x", "y", "z")):
            body[:, i, j] = arr[:, col[f"{p}_{c}"]]
        if f"{p}_vx" in col:
            for j, c in enumerate(("vx", "vy", "vz")):
                body[:, i, 3 + j] = arr[:, col[f"{p}_{c}"]]
        else:
            body[:, i, 3:] = central_differences(t_arr, body[:, i, :3])
    outputs = {name: arr[:, col[name]].copy() for name in OUTPUT_COLUMNS if name in col}
    return Track(path, t_arr, body, outputs)


# -- BVH ----------------------------------------------------------------------------------------------------
_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_SIDES = {"left": "left", "l": "left", "right": "right", "r": "right"}
CENTRE_JOINTS = {
    "pelvis": ("hips", "pelvis", "hip"),
    "chest": ("chest", "spine1", "spine2", "spine", "upperchest", "thorax"),
    "neck": ("neck", "neck1"),
    "head": ("head",),
}
SIDE_JOINTS = {
    "shoulder": ("arm", "upperarm", "shldr", "humerus", "shoulder"),
    "elbow": ("forearm", "lowerarm", "elbow"),
    "wrist": ("wrist", "hand"),
}
_HAND_HINTS = ("middle", "index", "finger", "palm")


def joint_key(name: str) -> tuple[str | None, str]:
    """``(side, part)`` of a BVH joint name: ``"mixamorig:LeftForeArm"`` -> ``("left", "forearm")``,
    ``"lShldr"`` -> ``("left", "shldr")``, ``"upperarm.R"`` -> ``("right", "upperarm")``, ``"Spine1"`` ->
    ``(None, "spine1")``."""
    base = name.rsplit(":", 1)[-1]
    tokens = [t.lower() for chunk in re.split(r"[^A-Za-z0-9]+", base) for t in _CAMEL.findall(chunk)]
    side = None
    if len(tokens) > 1 and tokens[0] in _SIDES:
        side = _SIDES[tokens.pop(0)]
    elif len(tokens) > 1 and tokens[-1] in _SIDES:
        side = _SIDES[tokens.pop()]
    return side, "".join(tokens)


def map_joints(nodes: Sequence[Any], path: Path) -> list[int]:
    """Indices into ``nodes`` (pybvh's nodes: joints and end sites) of the twelve ``BODY_POINTS``."""
    keys = {i: joint_key(n.name) for i, n in enumerate(nodes) if not n.is_end_site()}
    index = {id(n): i for i, n in enumerate(nodes)}
    names = [n.name for n in nodes if not n.is_end_site()]

    def find(side: str | None, parts: Sequence[str]) -> int | None:
        for part in parts:
            for i, key in keys.items():
                if key == (side, part):
                    return i
        return None

    def missing(point: str, looked: str) -> TrackError:
        shown = ", ".join(names[:40]) + (", ..." if len(names) > 40 else "")
        return TrackError(f"{path}: no joint for body point {point} (looked for {looked}; the file's joints: {shown})")

    found: dict[str, int] = {}
    for point, parts in CENTRE_JOINTS.items():
        i = find(None, parts)
        if i is None and point == "pelvis":
            i = next((j for j, n in enumerate(nodes) if n.is_root()), None)
        if i is None:
            raise missing(point, ", ".join(p.capitalize() for p in parts))
        found[point] = i
    for side in ("left", "right"):
        cap = side.capitalize()
        for point, parts in SIDE_JOINTS.items():
            i = find(side, parts)
            if i is None:
                raise missing(f"{side}_{point}", ", ".join(cap + p.capitalize() for p in parts))
            found[f"{side}_{point}"] = i
        wrist = nodes[found[f"{side}_wrist"]]
        children = list(getattr(wrist, "children", []))
        hand = None
        if keys[found[f"{side}_wrist"]][1] == "wrist":
            hand = next((index[id(c)] for c in children if not c.is_end_site() and
                         keys[index[id(c)]] == (side, "hand")), None)
        for hint in _HAND_HINTS:
            if hand is None:
                hand = next((index[id(c)] for c in children if not c.is_end_site() and
                             hint in keys[index[id(c)]][1]), None)
        if hand is None:
            hand = next((index[id(c)] for c in children if c.is_end_site()), None)
        if hand is None:
            hand = next((index[id(c)] for c in children if "thumb" not in keys[index[id(c)]][1]), None)
        if hand is None:
            raise missing(f"{side}_hand", f"a finger joint or an End Site under {wrist.name}")
        found[f"{side}_hand"] = hand
    return [found[p] for p in BODY_POINTS]


def read_bvh(path: str | Path, *, stance: tuple[float, float] = (0.0, 0.0), facing: float = 0.0,
             floor_z: float = 0.0, scale: float | None = None, origin: Sequence[float] | None = None,
             yaw: float = 0.0, up: str = "y", stature: float = 1.75) -> Track:
    """A BVH file as a body track in the cell's world frame (the module's mapping, units, axes and placement)."""
    import warnings

    import pybvh

    path = Path(path)
    if up not in ("y", "z"):
        raise TrackError(f"{path}: up: expected 'y' or 'z', got {up!r}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bvh = pybvh.read_bvh_file(path, world_up=f"+{up}")
            nodes = list(bvh.nodes)
            if bvh.frame_count < 1:
                raise TrackError(f"{path}: no frames in its MOTION section")
            positions = np.asarray(bvh.node_positions(), dtype=float)  # (frames, nodes, 3), BVH units
            rest = np.asarray(bvh.rest_pose_positions(), dtype=float)
            frame_time = float(bvh.frame_time)
    except TrackError:
        raise
    except Exception as exc:  # the reader's own word on a malformed file, on one line
        raise TrackError(f"{path}: not a BVH file it can read: {' '.join(str(exc).split()) or type(exc).__name__}") \
            from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise TrackError(f"{path}: Frame Time must be a number of seconds > 0, got {frame_time!r}")
    idx = map_joints(nodes, path)
    pts = positions[:, idx, :]
    rest_pts = rest[idx, :]

    def body_frame(p: np.ndarray) -> np.ndarray:
        """(forward, left, up) in BVH units."""
        if up == "y":
            return np.stack([p[..., 2], p[..., 0], p[..., 1]], axis=-1)
        return np.stack([p[..., 1], -p[..., 0], p[..., 2]], axis=-1)

    local = body_frame(pts)
    if scale is None:
        span = float(np.linalg.norm(rest_pts[BODY_POINTS.index("head")] - rest_pts[BODY_POINTS.index("pelvis")]))
        if not span > 0:
            raise TrackError(f"{path}: the rest pose puts the head on the pelvis: give a scale")
        scale = 1.0 if 0.25 <= span <= 1.0 else 0.01 if 25.0 <= span <= 100.0 else PELVIS_TO_HEAD * stature / span
    if not (math.isfinite(scale) and scale > 0):
        raise TrackError(f"{path}: scale must be a number > 0 (metres per BVH unit), got {scale!r}")
    if origin is None:
        root = next(i for i, n in enumerate(nodes) if n.is_root())
        o = body_frame(positions[0, root, :]).copy()
        o[2] = 0.0  # the floor point below the root
    else:
        if len(origin) != 3:
            raise TrackError(f"{path}: origin: expected 3 BVH coordinates, got {origin!r}")
        o = body_frame(np.asarray(origin, dtype=float))
    local = (local - o) * scale
    heading = facing + yaw
    c, s = math.cos(heading), math.sin(heading)
    world = np.empty_like(local)
    world[..., 0] = stance[0] + c * local[..., 0] - s * local[..., 1]
    world[..., 1] = stance[1] + s * local[..., 0] + c * local[..., 1]
    world[..., 2] = floor_z + local[..., 2]
    t = np.arange(len(world), dtype=float) * frame_time
    body = np.zeros((len(t), len(BODY_POINTS), 6))
    body[:, :, :3] = world
    body[:, :, 3:] = central_differences(t, world)
    return Track(path, t, body, {})


def read_track(path: str | Path, **bvh: Any) -> Track:
    """A CSV or BVH track by its suffix (``bvh``: :func:`read_bvh`'s placement keywords)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_csv(path)
    if suffix == ".bvh":
        return read_bvh(path, **bvh)
    raise TrackError(f"{path}: expected a .csv or .bvh track")


# -- playback -----------------------------------------------------------------------------------------------
class TrackHuman:
    """A recorded operator with the FMU adapter's ports (the module docstring gives every rule).

    Args:
        track: a :class:`Track`, or a ``.csv``/``.bvh`` file.
        handedness: ``"right"`` or ``"left"``: which hand point is the working hand.
        dwell_radius: m, how near the working hand must be to an ordered target to work on it.
        still_speed: m/s, the working hand's speed below which it does not move (``state``).
        safety_range: m, the ``safety_range`` output when the track has none.
        start_time: the simulated time of the first step (s).
        bvh: placement of a BVH track (:func:`read_bvh`: ``stance``, ``facing``, ``floor_z``, ``scale``,
            ``origin``, ``yaw``, ``up``, ``stature``).
    """

    def __init__(self, track: Track | str | Path, *, handedness: str = "right", dwell_radius: float = DWELL_RADIUS,
                 still_speed: float = STILL_SPEED, safety_range: float = 0.0, start_time: float = 0.0,
                 **bvh: Any) -> None:
        self.track = track if isinstance(track, Track) else read_track(track, **bvh)
        if handedness not in ("right", "left"):
            raise TrackError(f"{self.track.path}: handedness: expected right or left, got {handedness!r}")
        self.path = self.track.path
        self.dwell_radius = float(dwell_radius)
        self.still_speed = float(still_speed)
        self.safety_range = float(safety_range)
        self._times = self.track.t.tolist()
        self._hand = BODY_POINTS.index(f"{handedness}_hand")
        self._cols = {k: v.tolist() for k, v in self.track.outputs.items()}
        self.input_version = 0
        self.inputs_set = 0  # set_inputs calls (the recording does not obey them)
        self.inputs: dict[str, float] = {"command": 0}
        self.t = float(start_time)
        self.tasks_done = 0
        self._order: dict[str, Any] | None = None
        self._order_key: tuple | None = None
        self._closed = False
        self._i = self._index(self.t)
        self._held = self._past_end(self.t)
        self._out: HumanOutputs | None = None

    # -- where the track stands ---------------------------------------------------------------------------
    def _index(self, t: float) -> int:
        return max(0, bisect_right(self._times, t + _tol(t)) - 1)

    def _past_end(self, t: float) -> bool:
        return t > self._times[-1] + _tol(t)

    def _hand_at(self, i: int) -> np.ndarray:
        return self.track.body[i, self._hand, :3]

    def _near(self, i: int) -> bool:
        o = self._order
        return o is not None and float(np.linalg.norm(self._hand_at(i) - o["target"])) <= self.dwell_radius

    # -- ports ----------------------------------------------------------------------------------------------
    def set_inputs(self, **named: Any) -> None:
        """Accepted and counted (``input_version``, ``inputs_set``), not obeyed; a command 1 is an order whose
        completion the shadow watches for."""
        flat: dict[str, Any] = {}
        for name, value in named.items():
            names = _VECTOR_INPUTS.get(name)
            if names is None:
                if name not in INPUT_NAMES:
                    raise TrackError(f"{self.path}: set_inputs: unknown input {name!r}; known: "
                                     f"{', '.join(INPUT_NAMES)}")
                flat[name] = value
            else:
                flat.update(zip(names, value, strict=True))
        self.input_version += 1
        self.inputs_set += 1
        self.inputs.update(flat)
        if "command" in flat or "target_x" in flat or "target_y" in flat or "target_z" in flat:
            cmd = int(self.inputs.get("command", 0))
            target = tuple(float(self.inputs.get(k, 0.0)) for k in ("target_x", "target_y", "target_z"))
            key = (cmd, target)
            if cmd != 1:
                self._order = None
            elif key != self._order_key:
                self._order = {"target": np.asarray(target), "work": float(self.inputs.get("work_time", 0.0)),
                               "t0": self.t, "dwell0": None}
                if self._near(self._i):
                    self._order["dwell0"] = self.t
            self._order_key = key
            self._out = None

    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` (where the last step ended) to ``t + h``: sample and hold."""
        if self._closed:
            raise TrackError(f"{self.path}: do_step after terminate()")
        if abs(t - self.t) > _tol(self.t):
            raise TrackError(f"{self.path}: do_step from t = {t!r} does not continue from the track's time "
                             f"{self.t!r}")
        if not (math.isfinite(h) and h >= 0):
            raise TrackError(f"{self.path}: do_step: step size must be >= 0, got {h!r}")
        t_end = t + h
        new = self._index(t_end)
        o = self._order
        for i in range(self._i + 1, new + 1):
            if o is None:
                break
            ti = self._times[i]
            if self._near(i):
                if o["dwell0"] is None:
                    o["dwell0"] = max(ti, o["t0"])
            else:
                if o["dwell0"] is not None and ti - o["dwell0"] >= o["work"] - _tol(ti):
                    self._finish()
                    o = None
                    break
                o["dwell0"] = None
        if o is not None and o["dwell0"] is not None and t_end - o["dwell0"] >= o["work"] - _tol(t_end):
            self._finish()
        self._i = new
        self._held = self._past_end(t_end)
        self.t = t_end
        self._out = None

    def _finish(self) -> None:
        self.tasks_done += 1
        self._order = None

    def body(self) -> np.ndarray:
        """The body points now: a fresh (12, 6) array (held at rest after the track's end)."""
        b = self.track.body[self._i].copy()
        if self._held:
            b[:, 3:] = 0.0
        return b

    def outputs(self) -> HumanOutputs:
        if self._out is None:
            self._out = self._outputs()
        return self._out

    def _outputs(self) -> HumanOutputs:
        i, cols = self._i, self._cols
        hand = self._hand_at(i)
        v = self.track.body[i, self._hand, 3:]
        speed = 0.0 if self._held else float(np.linalg.norm(v))
        o = self._order
        dwelling = o is not None and o["dwell0"] is not None
        if "state" in cols:
            state = int(cols["state"][i])
        else:
            state = 2 if dwelling else 1 if speed > self.still_speed else 0
        nxt = self._times[i + 1] if i + 1 < len(self._times) and not self._held else NO_EVENT
        if "next_event_s" in cols and nxt < NO_EVENT:
            nxt = min(cols["next_event_s"][i], nxt)
        if dwelling:
            nxt = min(nxt, o["dwell0"] + o["work"])
        inferred = {
            "hand_x": float(hand[0]), "hand_y": float(hand[1]), "hand_z": float(hand[2]),
            "hand_speed_now": speed, "safety_range": self.safety_range,
            "standby_x": float(hand[0]), "standby_y": float(hand[1]), "standby_z": float(hand[2]),
            "next_event_s": nxt, "state": state, "tasks_done": self.tasks_done,
            "standby_direction": 0, "standby_intended": 0, "standby_count": 0, "standby_offscript": 0,
            "standby_rule": 0,
        }
        values = []
        for name in OUTPUT_COLUMNS:
            if name in cols and name not in ("next_event_s", "state") and not (self._held and name == "hand_speed_now"):
                x = cols[name][i]
                values.append(int(x) if name in INTEGER_OUTPUTS else x)
            else:
                values.append(inferred[name])
        return HumanOutputs._make(values)

    def outputs_dict(self, out: HumanOutputs | None = None) -> dict[str, float | int]:
        return (out if out is not None else self.outputs())._asdict()

    def terminate(self) -> None:
        self._closed = True

    def __enter__(self) -> TrackHuman:
        return self

    def __exit__(self, *exc: object) -> None:
        self.terminate()

    def __repr__(self) -> str:
        return f"TrackHuman({str(self.path)!r}, {len(self.track)} rows, t={self.t:g})"


def scenario_human(scenario: Any, cell: Any = None) -> TrackHuman:
    """The scenario's ``[human] track`` as the twin's human: placed at its stance and facing, its operator's hand
    working, the cell's (default: the scenario's) SR1 as ``safety_range``."""
    op = scenario.operator
    cell = scenario.product.cell if cell is None else cell
    return TrackHuman(op.track, handedness=op.handedness, safety_range=cell.sr1, stance=op.stance,
                      facing=op.facing, floor_z=cell.table_center[2] - FLOOR_BELOW_TOP, stature=op.stature)


# -- recording ----------------------------------------------------------------------------------------------
class RecordingHuman:
    """``inner`` (any human with the FMU adapter's ports) with every step written to ``path`` as a CSV track
    (the module docstring). Everything else is ``inner``'s."""

    HEADER = ("t_s", *BODY_COLUMNS, *OUTPUT_COLUMNS)

    def __init__(self, inner: Any, path: str | Path, start_time: float = 0.0) -> None:
        self.inner = inner
        self.path = Path(path)
        try:
            self._file = self.path.open("w", newline="")
        except OSError as exc:
            raise TrackError(f"{self.path}: cannot write the body track: {exc.strerror or exc}") from None
        self._file.write(",".join(self.HEADER) + "\n")
        self._pending: list[str] = []  # rows of a probe in progress (between get_state and set_state)
        self._marks: dict[int, int] = {}
        self._last_t = float(start_time)
        self.rows = 0
        self._put(self._row(float(start_time)))

    # input_version is inner's: the component compares it, and a probe sets it back.
    @property
    def input_version(self) -> int:
        return self.inner.input_version

    @input_version.setter
    def input_version(self, value: int) -> None:
        self.inner.input_version = value

    def _row(self, t: float) -> str:
        out = self.inner.outputs()
        body = np.asarray(self.inner.body(), dtype=float).reshape(-1).tolist()
        vals = [repr(float(t)), *map(repr, body)]
        vals += [str(int(v)) if name in INTEGER_OUTPUTS else repr(float(v)) for name, v in zip(OUTPUT_COLUMNS, out,
                                                                                              strict=True)]
        return ",".join(vals) + "\n"

    def _put(self, row: str) -> None:
        if self._marks:
            self._pending.append(row)
        elif self._file is not None:
            self._file.write(row)
            self.rows += 1

    def set_inputs(self, **named: Any) -> None:
        self.inner.set_inputs(**named)

    def do_step(self, t: float, h: float) -> None:
        self.inner.do_step(t, h)
        t_end = t + h
        if t_end > self._last_t or self._marks:
            if not self._marks:
                self._last_t = t_end
            self._put(self._row(t_end))

    def outputs(self) -> HumanOutputs:
        return self.inner.outputs()

    def outputs_dict(self, out: HumanOutputs | None = None) -> dict[str, float | int]:
        return self.inner.outputs_dict(out)

    def body(self) -> np.ndarray:
        return self.inner.body()

    def __getattr__(self, name: str) -> Any:
        inner = self.__dict__.get("inner")
        if inner is None:
            raise AttributeError(name)
        attr = getattr(inner, name)
        if name == "get_state":
            def get_state(*a: Any, **k: Any) -> Any:
                snap = attr(*a, **k)
                self._marks[id(snap)] = len(self._pending)
                return snap
            return get_state
        if name == "set_state":
            def set_state(state: Any, *a: Any, **k: Any) -> Any:
                result = attr(state, *a, **k)
                if id(state) in self._marks:
                    del self._pending[self._marks[id(state)]:]  # the probe's steps are undone
                return result
            return set_state
        if name == "release_state":
            def release_state(state: Any, *a: Any, **k: Any) -> Any:
                result = attr(state, *a, **k)
                self._marks.pop(id(state), None)
                if not self._marks:
                    rows, self._pending = self._pending, []
                    for row in rows:
                        self._put(row)
                return result
            return release_state
        return attr

    def terminate(self) -> None:
        """Terminate ``inner`` and close the track (idempotent)."""
        try:
            self.inner.terminate()
        finally:
            f, self._file = self._file, None
            self._pending, self._marks = [], {}  # a probe cut short is no part of the run
            if f is not None:
                f.close()

    def __repr__(self) -> str:
        return f"RecordingHuman({self.inner!r}, {str(self.path)!r})"
