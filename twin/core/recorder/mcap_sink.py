"""MCAP sink: Foxglove protobuf schemas where one exists, JSON schema channels otherwise.

Topics (docs/ARCHITECTURE.md): ``/tf`` (``foxglove.FrameTransforms``: every
robot link, the TCP, the hand and every body point ``human/<point>``), ``/scene``
(``foxglove.SceneUpdate``: tasks coloured by state, the hand's safety sphere, the
robot's protective sphere, the operator's body capsules and the closest pair of
body part and robot link as a line),
``/log`` (``foxglove.Log``), and JSON channels ``/events`` (every record of
the event vocabulary, for offline review), ``/planner/decision``, ``/kpi``,
``/can``, ``/human`` and ``/supervisor`` (interventions, ``twin.live``). The resolved scenario and configuration are MCAP
metadata records (``scenario``, ``config``), so a run can be reproduced from
its log alone. Log times are simulated time in nanoseconds.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

from twin.core import body as bodymod
from twin.core.events import CanFrame, DecisionMade, Frame, Record, SupervisorAction

BODY_FRAMES = tuple(bodymod.FRAME_PREFIX + p for p in bodymod.BODY_POINTS)
BODY_COLOUR = (0.95, 0.72, 0.55, 0.85)


class _RecordFile:
    """The MCAP's file, unbuffered: the writer hands it whole records, so after each successful ``write``
    the file ends on a record boundary. When a write fails (a full disk) the file is cut back to the last
    boundary and, on close, ends with DataEnd + Footer + magic: the records written before stay readable."""

    def __init__(self, path: Path):
        self._raw = open(path, "wb", buffering=0)  # noqa: SIM115 - closed by close()
        self.good = 0
        self.failed: OSError | None = None

    def write(self, data: bytes) -> int:
        if self.failed is not None:
            raise self.failed
        view = memoryview(data)
        try:
            while view:
                view = view[self._raw.write(view):]
        except OSError as exc:
            self.failed = exc
            self._raw.truncate(self.good)
            self._raw.seek(self.good)
            raise
        self.good = self._raw.tell()
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        pass

    def seal(self) -> None:
        """After a failed write: end the file where the last whole record ended (a summary-less MCAP)."""
        from mcap.data_stream import RecordBuilder
        from mcap.records import DataEnd, Footer

        b = RecordBuilder()
        DataEnd(0).write(b)
        Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
        try:
            self._raw.write(b.end() + b"\x89MCAP0\r\n")
        except OSError:
            self._raw.truncate(self.good)

    def close(self) -> None:
        self._raw.close()

WORLD = "world"
STATE_COLOURS = {
    "pending": (0.1, 0.1, 0.1, 1.0),
    "active": (0.1, 0.4, 1.0, 1.0),
    "done": (0.6, 0.6, 0.6, 0.4),
    "failed": (1.0, 0.2, 0.1, 1.0),
}

PROTOBUF_TOPICS = (("/tf", FrameTransforms), ("/scene", SceneUpdate), ("/log", Log))
JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "/events": {"type": "object", "properties": {"kind": {"type": "string"}, "t_s": {"type": "number"}},
                "required": ["kind", "t_s"]},
    "/planner/decision": {"type": "object", "properties": {
        "round": {"type": "integer"}, "decision": {"type": "array"}, "preview": {"type": "array"},
        "cost": {"type": ["number", "null"]}}},
    "/kpi": {"type": "object", "properties": {
        "t_s": {"type": "number"}, "separation_m": {"type": "number"}, "protective_distance_m": {"type": "number"},
        "stop_distance_m": {"type": "number"}, "safety_range_m": {"type": "number"},
        "speed_override": {"type": "number"}, "tcp_speed": {"type": "number"}}},
    "/can": {"type": "object", "properties": {
        "t_s": {"type": "number"}, "id": {"type": "integer"}, "name": {"type": "string"},
        "direction": {"type": "string"}, "data_hex": {"type": "string"}, "signals": {"type": "object"}}},
    "/human": {"type": "object", "properties": {"t_s": {"type": "number"}}},
    "/supervisor": {"type": "object", "properties": {
        "t_s": {"type": "number"}, "seq": {"type": "integer"}, "client_id": {"type": "integer"},
        "client": {"type": "string"}, "action": {"type": "string"}, "accepted": {"type": "boolean"},
        "detail": {"type": "string"}, "round": {"type": ["integer", "null"]}, "task": {"type": ["string", "null"]},
        "worker": {"type": ["string", "null"]}}, "required": ["t_s", "action", "accepted"]},
}


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _stamp(t: float) -> Timestamp:
    ns = _ns(t)
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


class McapSink:
    def __init__(self, path: Path, task_positions: dict[str, tuple[float, float, float]], *,
                 task_radius: float = 0.006, body_radii=None):
        self.path = Path(path)
        self._fh = _RecordFile(self.path)
        self.writer = Writer(self._fh, compression=CompressionType.ZSTD, chunk_size=512 * 1024)
        self.writer.start(profile="", library="hrc-twin")
        self.channels: dict[str, int] = {}
        self.seq: dict[str, int] = {}
        for topic, cls in PROTOBUF_TOPICS:
            sid = register_schema(self.writer, cls)
            self.channels[topic] = self.writer.register_channel(topic=topic, message_encoding="protobuf",
                                                                schema_id=sid)
        for topic, schema in JSON_SCHEMAS.items():
            sid = self.writer.register_schema(name=topic.strip("/").replace("/", "."), encoding="jsonschema",
                                              data=json.dumps(schema).encode())
            self.channels[topic] = self.writer.register_channel(topic=topic, message_encoding="json",
                                                                schema_id=sid)
        self.task_positions = task_positions
        self.task_radius = task_radius
        self.body_radii = None if body_radii is None else [float(r) for r in body_radii]
        self._last_states: dict[str, str] | None = None
        self._last_scene_t = -1.0
        self._closed = False
        self._tf: FrameTransforms | None = None
        self._scene_msg: SceneUpdate | None = None
        self._can_heads: dict[tuple, str] = {}
        self.messages = 0
        # ``tap(topic, log_time_ns, data)`` sees every message as written (the live server, ``twin.live``).
        self.tap = None

    # -- plumbing ------------------------------------------------------------------------
    def _write(self, topic: str, t: float, data: bytes) -> None:
        n = self.seq.get(topic, 0)
        self.seq[topic] = n + 1
        ns = _ns(t)
        self.writer.add_message(channel_id=self.channels[topic], log_time=ns, publish_time=ns, data=data, sequence=n)
        self.messages += 1
        if self.tap is not None:
            self.tap(topic, ns, data)

    def _json(self, topic: str, t: float, obj: dict[str, Any]) -> None:
        self._write(topic, t, json.dumps(obj, separators=(",", ":"), sort_keys=True).encode())

    # -- sink API ------------------------------------------------------------------------
    def start(self, meta: dict[str, Any]) -> None:
        for name, data in meta.items():
            self.writer.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True)
                                            for k, v in data.items()})

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        self.writer.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True)
                                        for k, v in data.items()})

    def event(self, t: float, record: Record) -> None:
        payload = record.to_json()
        payload["t_s"] = t
        self._json("/events", t, payload)
        if isinstance(record, DecisionMade):
            self._json("/planner/decision", t, payload)
        elif isinstance(record, SupervisorAction):
            self._json("/supervisor", t, payload)
        log = Log(timestamp=_stamp(t), level=record.level, message=record.text(), name=record.kind)
        self._write("/log", t, log.SerializeToString())

    def can(self, frame: CanFrame) -> None:
        # The device repeats the same few frames (idle status, heartbeat): the JSON of a frame without its
        # time is kept per (id, data, direction), and "t_s" -- the last key in sorted order -- appended.
        key = (frame.arbitration_id, frame.data, frame.direction, frame.name)
        head = self._can_heads.get(key)
        if head is None:
            body = frame.to_json()
            del body["t_s"]
            if not body or max(body) >= "t_s":
                self._json("/can", frame.t, frame.to_json())
                return
            head = json.dumps(body, separators=(",", ":"), sort_keys=True)[:-1] + ',"t_s":'
            if len(self._can_heads) < 4096:
                self._can_heads[key] = head
        self._write("/can", frame.t, (head + json.dumps(frame.t) + "}").encode())

    def human(self, t: float, outputs: dict[str, float]) -> None:
        self._json("/human", t, {"t_s": t, **outputs})

    def kpi(self, t: float, values: dict[str, Any]) -> None:
        self._json("/kpi", t, {"t_s": t, **values})

    def frame(self, frame: Frame) -> None:
        t = frame.t
        ns = _ns(t)
        msg = self._tf
        body = frame.body
        extra = ("tcp", "hand", *(BODY_FRAMES if body is not None else ()))
        if msg is None or len(msg.transforms) != len(frame.link_poses) + len(extra):
            # Built once; later frames only overwrite the numbers (protobuf construction is the cost).
            msg = self._tf = FrameTransforms()
            for child in (*frame.link_poses, *extra):
                msg.transforms.append(FrameTransform(parent_frame_id=WORLD, child_frame_id=child,
                                                     rotation=Quaternion(w=1.0)))
        tfs = msg.transforms
        sec, nanos = divmod(ns, 1_000_000_000)
        for k, (p, q) in enumerate(frame.link_poses.values()):
            tf = tfs[k]
            tf.timestamp.seconds, tf.timestamp.nanos = sec, nanos
            tr, rot = tf.translation, tf.rotation
            tr.x, tr.y, tr.z = p[0], p[1], p[2]
            rot.w, rot.x, rot.y, rot.z = q[0], q[1], q[2], q[3]
        n = len(frame.link_poses)
        points = [frame.tcp, frame.hand, *(body[:, :3].tolist() if body is not None else ())]
        for tf, p in zip(tfs[n:], points, strict=True):
            tf.timestamp.seconds, tf.timestamp.nanos = sec, nanos
            tr = tf.translation
            tr.x, tr.y, tr.z = p[0], p[1], p[2]
        self._write("/tf", t, msg.SerializeToString())
        if frame.task_states != self._last_states or t - self._last_scene_t >= 0.1:
            self._scene(frame)

    def _scene(self, frame: Frame) -> None:
        t = frame.t
        up = self._scene_msg
        if up is None:
            # Built once; later updates only overwrite numbers and colours.
            up = self._scene_msg = SceneUpdate()
            tasks = SceneEntity(frame_id=WORLD, id="tasks")
            d = 2 * self.task_radius
            for tid in self.task_positions:
                p = self.task_positions[tid]
                tasks.spheres.append(SpherePrimitive(
                    pose=Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(w=1.0)),
                    size=Vector3(x=d, y=d, z=d), color=Color()))
            hand = SceneEntity(frame_id=WORLD, id="hand_safety_range")
            hand.spheres.append(SpherePrimitive(pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
                                                size=Vector3(), color=Color(r=1.0, g=0.8, b=0.1, a=0.25)))
            robot = SceneEntity(frame_id=WORLD, id="protective_distance")
            robot.spheres.append(SpherePrimitive(pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
                                                 size=Vector3(), color=Color()))
            up.entities.extend([tasks, hand, robot])
            if frame.body is not None and self.body_radii is not None:
                up.entities.extend(self._body_entities())
        ns = _ns(t)
        tasks, hand, robot = up.entities[:3]
        for e in up.entities:
            e.timestamp.seconds, e.timestamp.nanos = divmod(ns, 1_000_000_000)
        if frame.task_states != self._last_states:
            for sphere, tid in zip(tasks.spheres, self.task_positions, strict=True):
                c = sphere.color
                c.r, c.g, c.b, c.a = STATE_COLOURS.get(frame.task_states.get(tid, "pending"),
                                                       STATE_COLOURS["pending"])
            self._last_states = dict(frame.task_states)
        for entity, centre, radius in ((hand, frame.hand, frame.safety_range),
                                       (robot, frame.tcp, frame.protective_distance)):
            sphere = entity.spheres[0]
            pos = sphere.pose.position
            pos.x, pos.y, pos.z = centre[0], centre[1], centre[2]
            size = sphere.size
            size.x = size.y = size.z = 2 * radius
        c = robot.spheres[0].color
        if frame.speed_override == 0:
            c.r, c.g, c.b, c.a = 1.0, 0.1, 0.1, 0.2
        else:
            c.r, c.g, c.b, c.a = 0.1, 0.8, 0.2, 0.12
        if len(up.entities) == 5:
            self._pose_body(up.entities[3], up.entities[4], frame)
        self._write("/scene", t, up.SerializeToString())
        self._last_scene_t = t

    def _body_entities(self) -> tuple[SceneEntity, SceneEntity]:
        """The operator's capsules (a cylinder between two spheres each; a sphere for the head) and the closest
        pair as a line; posed by :meth:`_pose_body`."""
        body = SceneEntity(frame_id=WORLD, id="human_body")
        col = Color(r=BODY_COLOUR[0], g=BODY_COLOUR[1], b=BODY_COLOUR[2], a=BODY_COLOUR[3])
        for cap in bodymod.CAPSULES:
            if not cap.is_sphere:
                body.cylinders.append(CylinderPrimitive(pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
                                                        size=Vector3(), bottom_scale=1.0, top_scale=1.0, color=col))
            for _ in range(1 if cap.is_sphere else 2):
                body.spheres.append(SpherePrimitive(pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
                                                    size=Vector3(), color=col))
        pair = SceneEntity(frame_id=WORLD, id="closest_pair")
        pair.lines.append(LinePrimitive(type=LinePrimitive.LINE_STRIP, pose=Pose(orientation=Quaternion(w=1.0)),
                                        thickness=0.004, scale_invariant=False,
                                        points=[Point3(), Point3()], color=Color(r=1.0, g=0.85, b=0.1, a=1.0)))
        return body, pair

    def _pose_body(self, body_entity: SceneEntity, pair: SceneEntity, frame: Frame) -> None:
        import math

        pts = frame.body[:, :3].tolist()
        cyl, sph = iter(body_entity.cylinders), iter(body_entity.spheres)
        for cap, r in zip(bodymod.CAPSULES, self.body_radii, strict=True):
            a, b = pts[bodymod.POINT_INDEX[cap.a]], pts[bodymod.POINT_INDEX[cap.b]]
            ends = (a,) if cap.is_sphere else (a, b)
            for p in ends:
                s = next(sph)
                s.pose.position.x, s.pose.position.y, s.pose.position.z = p
                s.size.x = s.size.y = s.size.z = 2 * r
            if cap.is_sphere:
                continue
            c = next(cyl)
            d = [b[i] - a[i] for i in range(3)]
            length = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
            ux, uy, uz = (d[0] / length, d[1] / length, d[2] / length) if length > 1e-12 else (0.0, 0.0, 1.0)
            if uz < 0:  # a cylinder is symmetric: turn +z onto the upward half, never a half turn
                ux, uy, uz = -ux, -uy, -uz
            w = 1.0 + uz
            qn = math.sqrt(w * w + ux * ux + uy * uy)
            pos, rot = c.pose.position, c.pose.orientation
            pos.x, pos.y, pos.z = ((a[i] + b[i]) / 2 for i in range(3))
            rot.w, rot.x, rot.y, rot.z = w / qn, -uy / qn, ux / qn, 0.0
            c.size.x = c.size.y = 2 * r
            c.size.z = length
        line = pair.lines[0]
        if frame.closest is not None:
            (p0, p1) = frame.closest[0], frame.closest[1]
            for v, p in zip(line.points, (p0, p1), strict=True):
                v.x, v.y, v.z = float(p[0]), float(p[1]), float(p[2])
        col = line.color
        col.r, col.g, col.b = (1.0, 0.1, 0.1) if frame.speed_override == 0 else (1.0, 0.85, 0.1)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.writer.finish()
        except OSError:
            self._fh.seal()
            raise
        finally:
            self._fh.close()
