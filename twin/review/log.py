"""Read a run's ``run.mcap`` into plain Python data, for offline review.

Only the MCAP is read: the metadata records ``scenario`` and ``config``, the
JSON channels ``/events``, ``/kpi``, ``/can`` and ``/human``, and the Foxglove
protobuf channels ``/tf`` and ``/scene`` (for the top-view snapshots). The
file is read in one streaming pass with CRC checks, so a file cut short or a
file that is not one of our logs is reported as a :class:`ReviewError` (one
line naming the file and the problem) instead of a traceback.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrc_errors import UserError

RUN_FILE = "run.mcap"
REQUIRED_TOPICS = ("/events", "/kpi")
KPI_FIELDS = ("separation_m", "protective_distance_m", "stop_distance_m", "safety_range_m", "speed_override",
              "tcp_speed", "hand_speed", "hand_separation_m", "hand_to_robot_m")


class ReviewError(UserError):
    """A run folder or log that cannot be reviewed; the message is one line."""


@dataclass
class TfSample:
    """Where the tool, the hand and the robot links were at one instant (from ``/tf``)."""

    t: float
    frames: dict[str, tuple[float, float, float]]
    rotations: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)  # w, x, y, z


@dataclass
class SceneSample:
    """Task sphere colours at one instant (from ``/scene``), as task states."""

    t: float
    task_states: list[str]
    task_positions: list[tuple[float, float, float]]
    safety_range_m: float | None


@dataclass
class RunLog:
    """Everything a review needs from one ``run.mcap``."""

    path: Path
    scenario_meta: dict[str, Any]
    config: dict[str, Any]
    events: list[dict[str, Any]]
    kpi: dict[str, np.ndarray]
    final_kpi: dict[str, Any] | None
    can: list[dict[str, Any]]
    human: list[dict[str, Any]]
    tf: list[TfSample] = field(default_factory=list)
    scene: list[SceneSample] = field(default_factory=list)
    topics: dict[str, int] = field(default_factory=dict)
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)  # other metadata records, JSON-decoded
    contacts: list[tuple[float, dict[str, Any]]] = field(default_factory=list)  # (t_s, /kpi "contact")

    @property
    def run_dir(self) -> Path:
        return self.path.parent

    @property
    def scenario_raw(self) -> dict[str, Any]:
        """The resolved scenario (the TOML document as a dict)."""
        text = self.scenario_meta.get("toml")
        return json.loads(text) if text else {}

    @property
    def wall_clock(self) -> dict[str, Any]:
        """The run's wall-clock measurements (``wall_s``, ``rtf``, ``planner_latency_ms``), kept out of the
        deterministic message payloads in a metadata record of their own; empty if the log has none."""
        return self.metadata.get("wall_clock", {})

    @property
    def cell(self) -> dict[str, Any]:
        text = self.scenario_meta.get("cell")
        return json.loads(text) if text else {}

    @property
    def macro_step(self) -> float:
        h = self.config.get("macro_step")
        if h is None:
            started = self.first("run_started")
            h = started.get("macro_step_s") if started else None
        return float(h) if h else 0.01

    def of_kind(self, *kinds: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e.get("kind") in kinds]

    def first(self, kind: str) -> dict[str, Any] | None:
        return next((e for e in self.events if e.get("kind") == kind), None)

    def last(self, kind: str) -> dict[str, Any] | None:
        return next((e for e in reversed(self.events) if e.get("kind") == kind), None)


def resolve_run(target: str | Path) -> Path:
    """A run folder or its ``run.mcap`` -> the ``run.mcap`` path, or :class:`ReviewError`."""
    p = Path(target)
    if p.is_dir():
        mcap = p / RUN_FILE
        if not mcap.is_file():
            raise ReviewError(f"{p}: no {RUN_FILE} in this folder (is it a run folder written by `twin run`?)")
        return mcap
    if p.is_file():
        return p
    raise ReviewError(f"{p}: no such file or folder")


def read_run(target: str | Path, *, with_geometry: bool = True) -> RunLog:
    """Read ``target`` (a run folder or an MCAP file) in one streaming pass.

    Args:
        target: run folder or ``run.mcap``.
        with_geometry: also decode ``/tf`` and ``/scene`` (top-view snapshots); skip them for speed.

    Raises:
        ReviewError: missing, truncated, corrupt or foreign file (one line naming the file).
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    path = resolve_run(target)
    channels: dict[int, str] = {}
    schemas: dict[int, str] = {}
    meta: dict[str, dict[str, str]] = {}
    events: list[dict[str, Any]] = []
    kpi_rows: list[dict[str, Any]] = []
    final: dict[str, Any] | None = None
    can: list[dict[str, Any]] = []
    human: list[dict[str, Any]] = []
    raw_tf: list[tuple[int, bytes]] = []
    raw_scene: list[tuple[int, bytes]] = []
    counts: dict[str, int] = {}
    footer = False
    data_end = False
    try:
        with open(path, "rb") as fh:
            for rec in StreamReader(fh, skip_magic=False, validate_crcs=True).records:
                if isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    if topic is None:
                        raise ReviewError(f"{path}: message on unknown channel {rec.channel_id} (corrupt file)")
                    counts[topic] = counts.get(topic, 0) + 1
                    if topic in ("/events", "/kpi", "/can", "/human"):
                        obj = json.loads(rec.data)
                        if topic == "/events":
                            events.append(obj)
                        elif topic == "/kpi":
                            if obj.get("final"):
                                final = obj
                            else:
                                kpi_rows.append(obj)
                        elif topic == "/can":
                            can.append(obj)
                        else:
                            human.append(obj)
                    elif with_geometry and topic == "/tf":
                        raw_tf.append((rec.log_time, rec.data))
                    elif with_geometry and topic == "/scene":
                        raw_scene.append((rec.log_time, rec.data))
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Metadata):
                    meta[rec.name] = dict(rec.metadata)
                elif isinstance(rec, DataEnd):
                    data_end = True
                elif isinstance(rec, Footer):
                    footer = True
    except ReviewError:
        raise
    except McapError as exc:
        name = type(exc).__name__
        if name == "InvalidMagic":
            raise ReviewError(f"{path}: not an MCAP file (bad magic bytes)") from None
        if name == "EndOfFile":
            raise ReviewError(f"{path}: truncated MCAP file (ends before its footer; was the run killed?)") from None
        raise ReviewError(f"{path}: unreadable MCAP file ({name}: {exc})") from None
    except (ValueError, json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ReviewError(f"{path}: unreadable MCAP file ({type(exc).__name__}: {first})") from None
    except Exception as exc:  # noqa: BLE001 - a corrupt record can fail anywhere in the decoder
        raise ReviewError(f"{path}: unreadable MCAP file ({type(exc).__name__})") from None
    if not (footer and data_end):
        raise ReviewError(f"{path}: truncated MCAP file (no footer; was the run killed?)")
    topics = set(channels.values())
    missing = [t for t in REQUIRED_TOPICS if t not in topics]
    if missing or "scenario" not in meta or "config" not in meta:
        what = ", ".join([*missing, *(m for m in ("scenario", "config") if m not in meta)])
        raise ReviewError(f"{path}: not an hrc-twin run log (missing {what})")
    config = _decode(meta["config"])
    others = {name: _decode(rec) for name, rec in meta.items() if name not in ("scenario", "config")}
    kpi = {k: np.array([float(r.get(k, math.nan)) for r in kpi_rows]) for k in ("t_s", *KPI_FIELDS)}
    kpi["stopped"] = np.array([bool(r.get("stopped", False)) for r in kpi_rows])
    # The whole-body closest pair of each sample (body part, robot link), and the contacts (ISO/TS 15066 Annex A).
    kpi["closest_human_part"] = np.array([str(r.get("closest_human_part") or "") for r in kpi_rows])
    kpi["closest_robot_link"] = np.array([str(r.get("closest_robot_link") or "") for r in kpi_rows])
    if not any(r.get("hand_separation_m") is not None for r in kpi_rows):
        del kpi["hand_separation_m"], kpi["hand_to_robot_m"]  # a log from before the body: hand-only
    contacts = [(float(r["t_s"]), r["contact"]) for r in kpi_rows if r.get("contact")]
    log = RunLog(path=path, scenario_meta=meta["scenario"], config=config, events=events, kpi=kpi,
                 final_kpi=final, can=can, human=human, topics=counts, metadata=others, contacts=contacts)
    if with_geometry:
        log.tf = [_decode_tf(t, d) for t, d in raw_tf]
        log.scene = [_decode_scene(t, d) for t, d in raw_scene]
    return log


def _decode(record: dict[str, str]) -> dict[str, Any]:
    """Metadata values are JSON text, except plain strings such as ``run_id``."""
    out: dict[str, Any] = {}
    for k, v in record.items():
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _decode_tf(log_time: int, data: bytes) -> TfSample:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    msg = FrameTransforms.FromString(data)
    frames = {tr.child_frame_id: (tr.translation.x, tr.translation.y, tr.translation.z) for tr in msg.transforms}
    rotations = {tr.child_frame_id: (tr.rotation.w, tr.rotation.x, tr.rotation.y, tr.rotation.z)
                 for tr in msg.transforms}
    return TfSample(log_time / 1e9, frames, rotations)


def _state_of(rgba: tuple[float, float, float, float]) -> str:
    from twin.core.recorder.mcap_sink import STATE_COLOURS

    best, dist = "pending", math.inf
    for name, col in STATE_COLOURS.items():
        d = sum((a - b) ** 2 for a, b in zip(col, rgba, strict=True))
        if d < dist:
            best, dist = name, d
    return best


def _decode_scene(log_time: int, data: bytes) -> SceneSample:
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    msg = SceneUpdate.FromString(data)
    states: list[str] = []
    positions: list[tuple[float, float, float]] = []
    sr = None
    for ent in msg.entities:
        if ent.id == "tasks":
            for s in ent.spheres:
                c = s.color
                states.append(_state_of((c.r, c.g, c.b, c.a)))
                p = s.pose.position
                positions.append((p.x, p.y, p.z))
        elif ent.id == "hand_safety_range" and ent.spheres:
            sr = ent.spheres[0].size.x / 2
    return SceneSample(log_time / 1e9, states, positions, sr)
