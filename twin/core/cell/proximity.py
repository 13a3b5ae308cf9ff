"""Whole-body proximity: every part of the operator's body against every link of the robot, in MuJoCo.

The robot is measured by its own collision geometry: each UR5 link's STL collision mesh (the one the
physics uses) is wrapped in its tightest bounding capsule (:func:`robot_capsules`: the mesh's principal
axis, the radius of the farthest vertex from it, the shortest segment whose swept sphere still holds
every vertex), and the screwdriver by capsules around its housing and bit. A capsule is a conservative
stand-in -- every point of the mesh lies inside it -- with an exact, cheap distance, as speed and
separation monitors on real cells model a robot (sara-shield, for instance, uses capsules per link).
The operator's body is the capsules of :mod:`twin.core.body`, sized from the anthropometry.

Both sets are geoms of the compiled cell (``contype = conaffinity = 0``: they exert no contact forces,
a kinematic body neither pushes nor is pushed; they are checked against the robot only). The distance
is MuJoCo's ``mj_geomDistance`` (signed: negative when the two interpenetrate), asked only for the pairs
a bounding-sphere bound cannot rule out: the pairs are taken in order of that lower bound until the bound
exceeds the best distance found, so the answer is the exact minimum over all pairs, usually after one to
three exact queries.

The hand-only figures stay beside it: the distance from the working hand's point to the robot's surface
(001's safety range SR1/SR2 is a range around the hand, 001 Eq. 1, now held against the whole robot).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

from twin.core import body as bodymod

# The UR5 links measured (LINK_NAMES less tool0, which has no geometry), then the screwdriver.
SAFETY_LINKS = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
                "wrist_3_link")
MESH_OF_LINK = {"base_link": "base", "shoulder_link": "shoulder", "upper_arm_link": "upperarm",
                "forearm_link": "forearm", "wrist_1_link": "wrist1", "wrist_2_link": "wrist2",
                "wrist_3_link": "wrist3"}
# The point of the working hand as a geom: a sphere of this radius (the distance adds it back).
HAND_POINT_RADIUS = 1e-3
# No pair is looked for beyond this distance (m): the cell is smaller.
DIST_MAX = 10.0


@dataclass(frozen=True)
class RobotCapsule:
    """A capsule fixed in one robot body: ``link`` names it in records, ``body`` is the MuJoCo body (without
    the arm prefix), ``a``/``b`` the segment's ends in that body's frame."""

    link: str
    body: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


def read_stl(path: Path) -> np.ndarray:
    """The distinct vertices of an STL file (binary or ASCII), (n, 3)."""
    data = path.read_bytes()
    if data[:5] == b"solid" and b"facet" in data[:512]:
        verts = [[float(x) for x in line.split()[1:4]] for line in data.decode("ascii", "replace").splitlines()
                 if line.strip().startswith("vertex")]
        return np.unique(np.asarray(verts, dtype=float), axis=0)
    (n,) = struct.unpack("<I", data[80:84])
    rec = np.frombuffer(data[84:84 + 50 * n], dtype=np.dtype([("n", "<3f4"), ("v", "<9f4"), ("attr", "<u2")]))
    return np.unique(rec["v"].reshape(-1, 3).astype(float), axis=0)


def bounding_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The capsule around ``points`` along their principal axis: radius of the farthest point from the axis
    (through the centre of their extent across it), ends as close together as covering every point allows."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    axis, e1, e2 = vt[0], vt[1], vt[2]
    across = np.stack([(points - c) @ e1, (points - c) @ e2], axis=1)
    mid = (across.max(axis=0) + across.min(axis=0)) / 2
    c = c + mid[0] * e1 + mid[1] * e2
    t = (points - c) @ axis
    perp = np.linalg.norm((points - c) - np.outer(t, axis), axis=1)
    r = float(perp.max())
    # A point at (t, d) is inside the cap at end s when (t - s)^2 + d^2 <= r^2.
    reach = np.sqrt(np.maximum(r * r - perp * perp, 0.0))
    ta, tb = float((t + reach).min()), float((t - reach).max())
    if ta > tb:
        ta = tb = (ta + tb) / 2
    return c + ta * axis, c + tb * axis, r


@lru_cache(maxsize=1)
def robot_capsules() -> tuple[RobotCapsule, ...]:
    """The UR5's links and the screwdriver as capsules, fitted once per process to the collision meshes."""
    from twin.core.cell.description import (
        MESH_DIR,
        TOOL_BIT_RADIUS,
        TOOL_HOUSING_LENGTH,
        TOOL_HOUSING_RADIUS,
        TOOL_TIP_OFFSET,
    )

    out = []
    for link in SAFETY_LINKS:
        a, b, r = bounding_capsule(read_stl(MESH_DIR / f"{MESH_OF_LINK[link]}.stl"))
        out.append(RobotCapsule(link, link, tuple(round(float(x), 6) for x in a),
                                tuple(round(float(x), 6) for x in b), round(r + 5e-4, 6)))
    # The screwdriver body's frame is tool0's: its housing and bit lie along z (twin.core.cell.scene._add_tool).
    out.append(RobotCapsule("tool_housing", "screwdriver", (0.0, 0.0, 0.0), (0.0, 0.0, TOOL_HOUSING_LENGTH),
                            TOOL_HOUSING_RADIUS))
    out.append(RobotCapsule("tool_bit", "screwdriver", (0.0, 0.0, TOOL_HOUSING_LENGTH), (0.0, 0.0, TOOL_TIP_OFFSET),
                            TOOL_BIT_RADIUS))
    return tuple(out)


_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
# Both ends of every body capsule in one index: the a ends in CAPSULES order, then the b ends.
_CAPSULE_AB = np.concatenate([bodymod.CAPSULE_A, bodymod.CAPSULE_B])


class Closest(NamedTuple):
    """The closest pair: signed surface distance (m; negative inside), the human capsule and robot link, the
    two surface points (human side, robot side), and where along the human segment (0 at ``a``, 1 at ``b``)."""

    distance: float
    human_part: str
    robot_link: str
    p_human: np.ndarray
    p_robot: np.ndarray
    s: float


class HandClosest(NamedTuple):
    """The working hand's point against the robot: distance from the point to the robot's surface."""

    distance: float
    robot_link: str
    p_robot: np.ndarray


class Proximity:
    """The whole-body distance in a compiled cell (built by :class:`twin.core.cell.scene.Cell`).

    Args:
        model, data: the cell's MuJoCo model and data.
        human_geoms: geom ids of the body capsules, in ``twin.core.body.CAPSULES`` order.
        human_mocap: mocap ids of their bodies, same order.
        hand_geom, hand_mocap: the working hand's point.
        robot_geoms: geom ids of the robot capsules, in :func:`robot_capsules` order.

    The robot's capsules are where the physics last put them (``geom_xpos``/``geom_xmat``, as the tool
    centre point is read). A body capsule is posed -- its world pose written into ``geom_xpos``/
    ``geom_xmat`` -- only when a pair with it is asked exactly: the bound needs only its centre and length.
    """

    def __init__(self, model, data, human_geoms, human_mocap, hand_geom: int, hand_mocap: int, robot_geoms):
        import mujoco

        self._dist = mujoco.mj_geomDistance
        self._objvel = mujoco.mj_objectVelocity
        self._obj_body = mujoco.mjtObj.mjOBJ_BODY
        self.model, self.data = model, data
        self.hg = [int(g) for g in human_geoms]
        self.hm = np.asarray(human_mocap, dtype=int)
        self.rg = np.asarray(robot_geoms, dtype=int)
        self.rg_list = [int(g) for g in robot_geoms]
        self.hand_geom, self.hand_mocap = int(hand_geom), int(hand_mocap)
        self.human_names = tuple(c.name for c in bodymod.CAPSULES)
        self.robot_names = tuple(c.link for c in robot_capsules())
        self.robot_body = [int(b) for b in model.geom_bodyid[self.rg]]
        self._rb_robot = np.asarray(model.geom_rbound[self.rg], dtype=float)
        self._sphere = [c.is_sphere for c in bodymod.CAPSULES]
        self._radius = np.array([float(model.geom_size[g, 0]) for g in self.hg])
        # Views on the model's and data's arrays, taken once (each attribute access makes a new array object).
        self._gxpos, self._gxmat = data.geom_xpos, data.geom_xmat
        self._gsize, self._grbound = model.geom_size, model.geom_rbound
        self._xpos = data.xpos
        self._robot_index = {name: j for j, name in enumerate(c.link for c in robot_capsules())}
        self._fromto = np.zeros(6)
        self._vel = np.zeros(6)
        self._posed = [False] * len(self.hg)
        self._n, self._nr = len(self.hg), len(self.rg_list)
        self.queries = 0  # exact distance queries asked (bench figures)
        self.body: np.ndarray | None = None
        # What set_body derives from the body's points, kept while they stay the same bytes (``_raw``): the
        # capsules' ends, centres, end-to-end vectors and half lengths, and whether every centre is finite.
        self._raw: bytes | None = None
        self._ab = self._a = self._b = self._centre = self._diff = None
        self._half: list[float] = [0.0] * len(self.hg)
        self._finite = False
        self._prev = None  # the points, ends, hand point and joints at the last measurement (coherent bounds)
        self._base: np.ndarray | None = None
        self._last_pair, self._last_hand = (0, 0), 0
        self._hand = None  # the working hand's point (set_body)
        self._odo_h: np.ndarray | None = None  # odometers of the coherent bounds (_advance)
        self._odo_r = 0.0
        self._oh: list[float] = []  # the body odometers as floats, during one measurement

    @property
    def radii(self) -> np.ndarray:
        """The body capsules' radii (m), ``twin.core.body.CAPSULES`` order."""
        return self._radius

    def set_radii(self, radii) -> None:
        """The body capsules' radii (m), ``twin.core.body.CAPSULES`` order (from the anthropometry)."""
        self._radius = np.asarray(radii, dtype=float)
        for g, r in zip(self.hg, self._radius, strict=True):
            self.model.geom_size[g, 0] = r
        self._prev = None  # other radii: the bounds start afresh

    def set_body(self, body: np.ndarray, hand) -> None:
        """The body's points ((12, >=3), ``twin.core.body.BODY_POINTS``) and the working hand's point for the next
        queries."""
        self.body = body
        raw = body[:, :3].tobytes()
        if raw != self._raw:  # new points (the same bytes as last time give what they gave: kept)
            self._raw = raw
            ab = self._ab = body[_CAPSULE_AB, :3]  # every capsule's a, then every capsule's b
            a, b = self._a, self._b = ab[:self._n], ab[self._n:]
            centre = ((a + b) * 0.5).tolist()
            diff = b - a
            self._half = (0.5 * np.sqrt(np.einsum("ij,ij->i", diff, diff))).tolist()
            self._centre, self._diff = centre, diff.tolist()
            # Any infinite or undefined coordinate makes this sum so (a large one may too: then only less is saved).
            self._finite = math.isfinite(sum([x + y + z for x, y, z in centre]))
        self._posed = [False] * self._n
        self._gxpos[self.hand_geom] = hand
        self._hand = hand

    def _pose(self, i: int) -> None:
        """Write body capsule ``i``'s world pose into the geom (z along its segment; a capsule is symmetric,
        so the axis is taken pointing up and the shortest rotation from +z never degenerates)."""
        g = self.hg[i]
        self._gxpos[g] = self._centre[i]
        half = self._half[i]
        if self._sphere[i] or half < 1e-12:
            self._gxmat[g] = _IDENTITY
        else:
            dx, dy, dz = self._diff[i]
            length = 2.0 * half
            ux, uy, uz = dx / length, dy / length, dz / length
            if uz < 0.0:
                ux, uy, uz = -ux, -uy, -uz
            k = 1.0 / (1.0 + uz)
            xy = -ux * uy * k
            self._gxmat[g] = (1.0 - ux * ux * k, xy, ux, xy, 1.0 - uy * uy * k, uy, -ux, -uy, uz)
            self._gsize[g, 1] = half
        self._grbound[g] = self._radius[i] + half
        self._posed[i] = True

    # -- distances --------------------------------------------------------------------------------------
    # Coherent bounds: for every pair the last exact distance, less how far either side can have moved since,
    # is a lower bound of its distance now (a point of a capsule moves no farther than the farther of its ends;
    # a point of the arm no farther than sum |dq| times the arm's reach, ROBOT_LEVER). Each query starts from the
    # last closest pair and asks exactly only the pairs whose bound is below the best distance found: the answer
    # is the exact minimum over every pair, usually after one or two queries.
    ROBOT_LEVER = 1.2  # m: no point of the arm or tool lies farther than this from a joint axis

    def _advance(self, q: list[float] | None, lag: float) -> None:
        """Move the odometers by how far each body capsule's ends, the hand point and the arm moved. The arm's
        capsules are where the last physics step's kinematics put them, which is ``q`` (joint positions, as
        floats) or ``q`` less one step of the joint velocities: ``lag`` (sum |qd| dt) bounds that difference, at
        each end of the interval."""
        ab = self._ab
        hand = self._hand
        if self._prev is None:
            self._base = np.full((self._n + 1, self._nr), -math.inf)
            self._odo_h = np.zeros(self._n + 1)
            self._odo_r = 0.0
        else:
            praw, pab, ph, pq, plag = self._prev
            # Points of the same bytes, all finite, moved by exactly 0: the odometers stay as they are.
            if praw != self._raw or not self._finite:
                d = ab - pab
                d2 = np.einsum("ij,ij->i", d, d)
                n = self._n
                self._odo_h[:-1] += np.sqrt(np.maximum(d2[:n], d2[n:]))
            self._odo_h[-1] += math.dist(hand, ph)
            if q is not None and pq is not None:
                dq = 0.0  # sum |q - pq|, in numpy's order
                for x, y in zip(q, pq, strict=True):
                    dq += abs(x - y)
                self._odo_r += (dq + lag + plag) * self.ROBOT_LEVER
            else:
                self._base.fill(-math.inf)  # no joint reading to bound the arm's motion: ask every pair again
        ph = hand if type(hand) is tuple else tuple(np.asarray(hand, dtype=float).tolist())
        self._prev = (self._raw, ab, ph, q, lag)

    def _query(self, i: int, j: int) -> float:
        """The exact distance of body capsule ``i`` (the hand point for ``i == n``) and robot capsule ``j``."""
        if i == self._n:
            dd = self._dist(self.model, self.data, self.hand_geom, self.rg_list[j], DIST_MAX, self._fromto)
            dd += HAND_POINT_RADIUS
        else:
            if not self._posed[i]:
                self._pose(i)
            dd = self._dist(self.model, self.data, self.hg[i], self.rg_list[j], DIST_MAX, self._fromto)
        self.queries += 1
        self._base[i, j] = dd + self._oh[i] + self._odo_r
        return dd

    def _search(self, lower: np.ndarray, r0: int, start: tuple[int, int]) -> tuple[float, int, int, np.ndarray]:
        """The exact minimum over the pairs of rows ``r0`` on, whose lower bounds are ``lower`` (flat, row by row,
        taken before any query of this search), from pair ``start``. The bound of ``start`` itself is never
        looked at again: its pair is asked first and skipped after, so an old or a new bound of it asks the same."""
        best = self._query(*start)
        bi, bj, best_ft = start[0], start[1], self._fromto.copy()
        cand = (lower < best).nonzero()[0]
        if len(cand):
            if len(cand) > 1:
                cand = cand[np.argsort(lower[cand], kind="stable")]
            nr = self._nr
            si, sj = start
            for k, bound in zip(cand.tolist(), lower[cand].tolist(), strict=True):
                if bound >= best:
                    break
                i, j = divmod(k, nr)
                i += r0
                if i == si and j == sj:
                    continue
                dd = self._query(i, j)
                if dd < best:
                    best, bi, bj, best_ft = dd, i, j, self._fromto.copy()
        return best, bi, bj, best_ft

    def measure(self, q: np.ndarray | None = None, lag: float = 0.0) -> tuple[Closest, HandClosest]:
        """The closest (body capsule, robot capsule) pair and the hand point's distance to the robot, exactly,
        for the body of :meth:`set_body` and the arm at joint positions ``q`` (``lag``: sum |qd| dt, see
        :meth:`_advance`); without ``q`` every pair is asked."""
        self._advance(None if q is None else np.asarray(q, dtype=float).tolist(), lag)
        n = self._n
        # Every pair's lower bound, once: a query changes only its own pair's.
        lower = self._base - self._odo_h[:, None]
        lower -= self._odo_r
        self._oh = self._odo_h.tolist()
        best, bi, bj, ft = self._search(lower[:n].ravel(), 0, self._last_pair)
        self._last_pair = (bi, bj)
        hd, _, hj, hft = self._search(lower[n], n, (n, self._last_hand))
        self._last_hand = hj
        p_h, p_r = ft[:3], ft[3:]
        closest = Closest(float(best), self.human_names[bi], self.robot_names[bj], p_h, p_r, self._along(bi, p_h))
        return closest, HandClosest(float(hd), self.robot_names[hj], hft[3:])

    def closest(self) -> Closest:
        """The closest (body capsule, robot capsule) pair, exactly (:meth:`measure` without joint positions: every
        pair is asked)."""
        return self.measure()[0]

    def _along(self, i: int, p: np.ndarray) -> float:
        a, b = self._a[i], self._b[i]
        ab = b - a
        den = float(ab @ ab)
        return 0.0 if den < 1e-18 else min(1.0, max(0.0, float((p - a) @ ab) / den))

    # -- speeds -----------------------------------------------------------------------------------------
    def robot_point_velocity(self, link: str, point: np.ndarray) -> tuple[float, float, float]:
        """World velocity of the robot's material point at ``point`` on ``link`` (MuJoCo's body velocity:
        the linear velocity at the body's origin plus omega x r)."""
        bid = self.robot_body[self._robot_index[link]]
        res = self._vel
        self._objvel(self.model, self.data, self._obj_body, bid, res, 0)
        wx, wy, wz, vx, vy, vz = res.tolist()
        ox, oy, oz = self._xpos[bid].tolist()
        px, py, pz = point.tolist()
        rx, ry, rz = px - ox, py - oy, pz - oz
        return (vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx)
