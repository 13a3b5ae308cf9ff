"""The operator's body as the cell sees it: twelve points, eleven capsules, and the body region of each.

The human-motion FMU (fmus/README.md) moves twelve points -- ``BODY_POINTS`` -- by whole-body
kinematics: a stance at the table, segment lengths from stature (Winter 2009, Fig. 4.1), an analytic
two-link arm. The cell wraps them in capsules (``CAPSULES``): a segment between two points and a radius,
a sphere where both ends are the same point. The capsules are what the robot's links are measured
against (speed and separation monitoring, contact limits), what the viewers draw, and what the MCAP
metadata record ``human_body`` lists, so that any tool can rebuild the body from ``/tf``.

Radii are fractions of stature, chosen against dm_control's CMU humanoid (``humanoid_CMU.xml``: upper arm
0.04 m, lower arm 0.03 m, hand 0.03-0.04 m, head 0.09-0.1 m, thorax 0.08-0.1 m at a stature of about
1.8 m) and rounded up, so that the capsules cover a clothed adult rather than a bare skeleton. Each
capsule names its ISO/TS 15066 Annex A body region (``planner.contact``); the head's region is the face
where the contact is on its front half (the side the chest faces), else the skull and forehead.

Nothing here imports the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The FMU's body points, in the order of its outputs (fmus/README.md); /tf frames are "human/<point>".
BODY_POINTS: tuple[str, ...] = (
    "pelvis", "chest", "neck", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)
POINT_INDEX = {name: i for i, name in enumerate(BODY_POINTS)}
FRAME_PREFIX = "human/"
# The stature the FMU defaults to (m); radii scale with stature / REFERENCE_STATURE.
REFERENCE_STATURE = 1.75


@dataclass(frozen=True)
class Capsule:
    """A body part: the segment between points ``a`` and ``b`` (the same point for a sphere), swept by a
    sphere of ``radius_fraction * stature``, in ISO/TS 15066 Annex A region ``region``."""

    name: str
    a: str
    b: str
    radius_fraction: float
    region: str

    def radius(self, stature: float) -> float:
        return self.radius_fraction * stature

    @property
    def is_sphere(self) -> bool:
        return self.a == self.b


CAPSULES: tuple[Capsule, ...] = (
    Capsule("abdomen", "pelvis", "chest", 0.070, "abdomen"),
    Capsule("chest", "chest", "neck", 0.070, "chest"),
    Capsule("shoulders", "left_shoulder", "right_shoulder", 0.034, "back_shoulders"),
    Capsule("neck", "neck", "head", 0.029, "neck"),
    Capsule("head", "head", "head", 0.060, "skull_forehead"),
    Capsule("left_upper_arm", "left_shoulder", "left_elbow", 0.025, "upper_arm"),
    Capsule("right_upper_arm", "right_shoulder", "right_elbow", 0.025, "upper_arm"),
    Capsule("left_forearm", "left_elbow", "left_wrist", 0.021, "lower_arm"),
    Capsule("right_forearm", "right_elbow", "right_wrist", 0.021, "lower_arm"),
    Capsule("left_hand", "left_wrist", "left_hand", 0.020, "hand"),
    Capsule("right_hand", "right_wrist", "right_hand", 0.020, "hand"),
)
CAPSULE_INDEX = {c.name: i for i, c in enumerate(CAPSULES)}
# Index arrays of each capsule's two points into BODY_POINTS (vectorised updates).
CAPSULE_A = np.array([POINT_INDEX[c.a] for c in CAPSULES])
CAPSULE_B = np.array([POINT_INDEX[c.b] for c in CAPSULES])


def radii(stature: float) -> np.ndarray:
    """Capsule radii (m) for an operator of ``stature`` (m), in ``CAPSULES`` order."""
    return np.array([c.radius(stature) for c in CAPSULES])


def working_hand(handedness: int) -> str:
    """The body point that works: ``right_hand`` for handedness 0, ``left_hand`` for 1 (FMU parameter)."""
    return "left_hand" if handedness == 1 else "right_hand"


def region_at(capsule: str, point, body: np.ndarray) -> str:
    """The ISO/TS 15066 region of ``capsule`` at surface ``point``: the head's front half (toward where the
    operator faces, from the shoulder line) is the face, the rest skull and forehead."""
    c = CAPSULES[CAPSULE_INDEX[capsule]]
    if c.name != "head":
        return c.region
    left, right = body[POINT_INDEX["left_shoulder"], :3], body[POINT_INDEX["right_shoulder"], :3]
    across = left - right
    forward = np.array([across[1], -across[0], 0.0])  # (left - right) x z: the way the chest faces
    norm = math.hypot(forward[0], forward[1])
    if norm < 1e-9:
        return c.region
    rel = np.asarray(point, dtype=float) - body[POINT_INDEX["head"], :3]
    return "face" if float(rel @ forward) / norm > 0.0 else "skull_forehead"


def metadata(stature: float, handedness: int = 0) -> dict:
    """The MCAP metadata record ``human_body``: every capsule as ``name``, ``a``, ``b`` (the ``/tf`` frames of
    its ends; the same frame twice for a sphere), ``radius`` (m), plus its region; values as JSON strings
    (MCAP metadata maps strings to strings)."""
    import json

    caps = [{"name": c.name, "a": FRAME_PREFIX + c.a, "b": FRAME_PREFIX + c.b,
             "radius": round(c.radius(stature), 6), "region": c.region} for c in CAPSULES]
    return {"capsules": json.dumps(caps), "points": json.dumps([FRAME_PREFIX + p for p in BODY_POINTS]),
            "stature_m": json.dumps(round(float(stature), 6)), "working_hand": FRAME_PREFIX + working_hand(handedness),
            "frame": "world"}


def segment_points(body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each capsule's two end points, (11, 3) each, from a (12, >=3) body array."""
    return body[CAPSULE_A, :3], body[CAPSULE_B, :3]
