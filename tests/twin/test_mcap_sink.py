"""The MCAP sink's /can payloads: the cached per-frame JSON is the frame's JSON, byte for byte."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from twin.core.events import CanFrame
from twin.core.recorder.mcap_sink import McapSink

sys.path.insert(0, str(Path(__file__).parent))
from mcap_log import messages  # noqa: E402


def test_can_payloads_are_the_frames_json(tmp_path) -> None:
    sink = McapSink(tmp_path / "run.mcap", {"a": (0.4, 0.0, 0.1)})
    sink.start({"scenario": {"name": "t"}})
    frames = []
    for i in range(300):
        # A repeating idle status, a heartbeat whose counter changes, and a command with another body.
        frames.append(CanFrame(0.1 * i, 0x181, bytes([0, 1, 0, 0]), "rx", "SD_Status", {"state": 1, "torque": 0.0}))
        frames.append(CanFrame(0.1 * i + 0.0005, 0x701, bytes([i % 256, 1]), "rx", "SD_Heartbeat",
                               {"alive": i % 256, "state": 1}))
        if i % 50 == 0:
            frames.append(CanFrame(0.1 * i + 1e-9, 0x201, bytes([i % 7]), "tx", "SD_Command", {"seq": i % 7}))
    for f in frames:
        sink.can(f)
    sink.close()
    got = [data for topic, _, data in messages(tmp_path / "run.mcap") if topic == "/can"]
    want = [json.dumps(f.to_json(), separators=(",", ":"), sort_keys=True).encode() for f in frames]
    assert got == want
