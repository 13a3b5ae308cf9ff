"""Rerun sink: ``run.rrd`` with the URDF robot animated on a ``sim_time`` timeline.

Continuous data (joint angles, hand and tool positions, separation, S_p,
speed override) is buffered and sent with ``send_columns`` in blocks, which
is two orders of magnitude cheaper than one ``rr.log`` per sample; discrete
events (decisions, task state changes, stops) are logged as they happen.
The recording carries the blueprint of ``twin.core.recorder.blueprint`` so the
viewer opens on the 3D cell, the distance plots and the text log.
"""

from __future__ import annotations

import os
import sysconfig
import warnings
from pathlib import Path
from typing import Any

import numpy as np

# The SDK's own log lines (e.g. a full disk, once per write) would break the one-line error the twin prints
# for the same failure; RUST_LOG set by the user still wins.
os.environ.setdefault("RUST_LOG", "off")
import rerun as rr  # noqa: E402
import rerun.urdf as rru  # noqa: E402

from twin.core.events import CanFrame, DecisionMade, Frame, ProtectiveStop, Record, SafetyViolation  # noqa: E402
from twin.core.recorder.blueprint import blueprint, cell_camera  # noqa: E402

STATE_COLOURS = {
    "pending": (25, 25, 25),
    "active": (30, 100, 255),
    "done": (160, 160, 160),
    "failed": (255, 50, 30),
}
FLUSH_EVERY = 500


def _package_root() -> str:
    return str(Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share")


class RerunSink:
    def __init__(self, path: Path, run_id: str, task_positions: dict[str, tuple[float, float, float]],
                 urdf_path: Path | None = None, serve: tuple[str, int] | None = None,
                 scenery: list[dict] | None = None, robot_base: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 body_radii=None):
        self.path = Path(path)
        self.rec = rr.RecordingStream("hrc-twin", recording_id=run_id)
        if serve is None:
            self.rec.save(str(self.path))
        else:  # live: the file, and a gRPC server on ``serve`` = (bind address, port) for a live viewer
            self.grpc = rr.GrpcServerSink(serve[0], serve[1], server_memory_limit="512MiB")
            self.rec.set_sinks(rr.FileSink(str(self.path)), self.grpc)
        self.task_ids = list(task_positions)
        self.task_xyz = np.array([task_positions[t] for t in self.task_ids], dtype=np.float32)
        self.urdf_path = urdf_path
        self.scenery = list(scenery or [])  # static boxes: table, legs, fixture, product (Cell.static_boxes)
        self.robot_base = robot_base
        self.joints: list[Any] = []
        self.body_radii = None if body_radii is None else np.asarray(body_radii, dtype=np.float32)
        self._buf: dict[str, list] = {k: [] for k in ("t", "q", "hand", "tcp", "sr", "sep", "sp", "stop", "ovr",
                                                      "body", "pair", "hsep")}
        self._last_states: dict[str, str] | None = None
        self._closed = False
        self.live = serve is not None
        self._texts: dict[str, list[tuple[float, str, str]]] = {}

    def start(self, meta: dict[str, Any]) -> None:
        rec = self.rec
        rec.send_blueprint(blueprint(cell_camera(self.scenery, self.robot_base) if self.scenery else None))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        # The URDF's links live in the named frame "world" (rerun.urdf); the cell's own entities join it, or the
        # 3D view would draw the arm alone (an entity path's implicit frame is "tf#/<path>", not connected to it).
        for path in ("world/tasks", "world/hand", "world/hand/safety_range", "world/tcp", "world/predicted_hand",
                     "world/human/body", "world/human/points", "world/human/closest_pair",
                     *(f"world/cell/{b['name']}" for b in self.scenery)):
            rec.log(path, rr.CoordinateFrame("world"), static=True)
        for b in self.scenery:
            rgba = [int(round(255 * c)) for c in b["rgba"]]
            rec.log(f"world/cell/{b['name']}", rr.Boxes3D(
                centers=[b["centre"]], half_sizes=[b["half_size"]], quaternions=[rr.Quaternion(xyzw=b["quat_xyzw"])],
                colors=[rgba], fill_mode="solid"), static=True)
        if self.urdf_path is not None:
            os.environ.setdefault("ROS_PACKAGE_PATH", _package_root())
            rec.log_file_from_path(self.urdf_path, static=True)
            tree = rru.UrdfTree.from_file_path(self.urdf_path)
            self.joints = [j for j in tree.joints() if j.joint_type in ("revolute", "continuous")]
        rec.log("world/tasks", rr.Points3D(self.task_xyz, radii=0.006, labels=self.task_ids,
                                           colors=[STATE_COLOURS["pending"]] * len(self.task_ids)), static=False)
        scenario = meta.get("scenario", {})
        rec.log("log/run", rr.TextLog(f"scenario {scenario.get('name', '?')}", level=rr.TextLogLevel.INFO))

    def event(self, t: float, record: Record) -> None:
        rec = self.rec
        rec.set_time("sim_time", duration=t)
        level = {1: rr.TextLogLevel.DEBUG, 2: rr.TextLogLevel.INFO, 3: rr.TextLogLevel.WARN,
                 4: rr.TextLogLevel.ERROR}.get(record.level, rr.TextLogLevel.INFO)
        path = "log/decisions" if isinstance(record, DecisionMade) else "log/events"
        text = record.text()
        self._text(path, t, text, level)
        if isinstance(record, DecisionMade) and record.predicted_human:
            rec.log("world/predicted_hand", rr.Points3D([record.predicted_human], radii=0.008,
                                                        colors=[(120, 120, 255)]))
        if isinstance(record, (ProtectiveStop, SafetyViolation)):
            self._text("log/safety", t, text, level)

    def _text(self, path: str, t: float, text: str, level) -> None:
        """A text-log line: at once to a live viewer, else kept and sent in columns with the frames (one
        ``rr.log`` per line costs about 0.2 ms)."""
        if self.live:
            self.rec.log(path, rr.TextLog(text, level=level))
            return
        self._texts.setdefault(path, []).append((t, text, str(level)))

    def can(self, frame: CanFrame) -> None:
        return None  # CAN traffic goes to MCAP and can.log; the viewer shows it through the text log only.

    def human(self, t: float, outputs: dict[str, float]) -> None:
        return None

    def kpi(self, t: float, values: dict[str, Any]) -> None:
        return None

    def frame(self, frame: Frame) -> None:
        b = self._buf
        b["t"].append(frame.t)
        b["q"].append(frame.q)
        b["hand"].append(frame.hand)
        b["tcp"].append(frame.tcp)
        b["sr"].append(frame.safety_range)
        b["sep"].append(frame.separation)
        b["sp"].append(frame.protective_distance)
        b["ovr"].append(frame.speed_override)
        if frame.body is not None and self.body_radii is not None:
            b["body"].append(np.asarray(frame.body[:, :3], dtype=np.float32))
            cl = frame.closest
            b["pair"].append(np.asarray([cl[0], cl[1]], dtype=np.float32) if cl is not None
                             else np.zeros((2, 3), np.float32))
            b["hsep"].append(frame.hand_separation if frame.hand_separation is not None else np.nan)
        if frame.task_states != self._last_states:
            self.rec.set_time("sim_time", duration=frame.t)
            colours = [STATE_COLOURS.get(frame.task_states.get(t, "pending"), STATE_COLOURS["pending"])
                       for t in self.task_ids]
            self.rec.log("world/tasks", rr.Points3D(self.task_xyz, radii=0.006, labels=self.task_ids,
                                                    colors=colours))
            self._last_states = dict(frame.task_states)
        if len(b["t"]) >= FLUSH_EVERY:
            self._flush()

    def _flush_texts(self) -> None:
        for path, rows in self._texts.items():
            if rows:
                self.rec.send_columns(path, indexes=[rr.TimeColumn("sim_time", duration=[r[0] for r in rows])],
                                      columns=rr.TextLog.columns(text=[r[1] for r in rows],
                                                                 level=[r[2] for r in rows]))
        self._texts = {}

    def _flush(self) -> None:
        self._flush_texts()
        b = self._buf
        n = len(b["t"])
        if n == 0:
            return
        rec = self.rec
        idx = [rr.TimeColumn("sim_time", duration=np.asarray(b["t"]))]
        ones = [1] * n
        hand = np.asarray(b["hand"], dtype=np.float32)
        tcp = np.asarray(b["tcp"], dtype=np.float32)
        sr = np.asarray(b["sr"], dtype=np.float32)
        rec.send_columns("world/hand", indexes=idx,
                         columns=rr.Points3D.columns(positions=hand, radii=np.full(n, 0.012, np.float32),
                                                     colors=np.tile(np.array([[255, 180, 40]], np.uint8), (n, 1))
                                                     ).partition(ones))
        rec.send_columns("world/hand/safety_range", indexes=idx,
                         columns=rr.Ellipsoids3D.columns(centers=hand, half_sizes=np.repeat(sr[:, None], 3, axis=1))
                         .partition(ones))
        rec.send_columns("world/tcp", indexes=idx,
                         columns=rr.Points3D.columns(positions=tcp, radii=np.full(n, 0.006, np.float32)
                                                     ).partition(ones))
        if len(b["body"]) == n:
            self._send_body(idx, n)
        for name, key in (("separation", "sep"), ("protective_distance", "sp"), ("safety_range", "sr"),
                          ("speed_override", "ovr"), *((("hand_separation", "hsep"),) if len(b["hsep"]) == n else ())):
            rec.send_columns(f"plots/{name}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=np.asarray(b[key], dtype=np.float64)))
        if self.joints:
            q = np.asarray(b["q"], dtype=np.float64)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for k, joint in enumerate(self.joints[: q.shape[1]]):
                    rec.send_columns(f"world/robot_joints/{joint.name}", indexes=idx,
                                     columns=joint.compute_transform_columns(q[:, k].tolist(), clamp=False))
        for k in b:
            b[k] = []

    def _send_body(self, idx, n: int) -> None:
        """The body's capsules, points and the closest pair, one row per frame (``send_columns``)."""
        from twin.core import body as bodymod

        b = self._buf
        pts = np.stack(b["body"])  # (n, 12, 3)
        a, e = pts[:, bodymod.CAPSULE_A], pts[:, bodymod.CAPSULE_B]
        d = e - a
        length = np.linalg.norm(d, axis=2)
        # A Rerun capsule starts at its translation and runs along its local +z: from the end with the lower z,
        # so the rotation from +z is never a half turn.
        down = d[..., 2] < 0
        start = np.where(down[..., None], e, a)
        u = np.where(down[..., None], -d, d) / np.maximum(length, 1e-12)[..., None]
        u[length < 1e-12] = (0.0, 0.0, 1.0)
        w = 1.0 + u[..., 2]
        q = np.stack([-u[..., 1], u[..., 0], np.zeros_like(w), w], axis=-1)  # x, y, z, w
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        m = len(bodymod.CAPSULES)
        rec = self.rec
        rec.send_columns("world/human/body", indexes=idx, columns=rr.Capsules3D.columns(
            lengths=length.reshape(-1).astype(np.float32), radii=np.tile(self.body_radii, n),
            translations=start.reshape(-1, 3).astype(np.float32), quaternions=q.reshape(-1, 4).astype(np.float32),
            colors=np.tile(np.array([[242, 184, 140, 220]], np.uint8), (n * m, 1))).partition([m] * n))
        rec.send_columns("world/human/points", indexes=idx, columns=rr.Points3D.columns(
            positions=pts.reshape(-1, 3), radii=np.full(n * len(bodymod.BODY_POINTS), 0.008, np.float32))
            .partition([len(bodymod.BODY_POINTS)] * n))
        pair = np.stack(b["pair"])
        rec.send_columns("world/human/closest_pair", indexes=idx, columns=rr.LineStrips3D.columns(
            strips=list(pair), radii=np.full(n, 0.002, np.float32),
            colors=np.tile(np.array([[255, 215, 25]], np.uint8), (n, 1))).partition([1] * n))

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._flush()
        finally:
            self.rec.flush()
            self.rec.disconnect()
