"""A run's logs: the recorder's sinks opened into the run folder, the metadata records an audit needs (the
scenario with its source and hash, the configuration, the body's geometry), and ``summary.json`` written
atomically, with room reserved from the start so a disk that fills up still gets a summary marked incomplete.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from twin.core.scenario import Scenario


class RunLogs:
    """The logging half of :class:`twin.core.orchestrator.Twin`."""

    def _open_logs(self) -> None:
        from twin.core.recorder import Recorder

        if self.out_dir:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._reserve_summary()
        if not (self.out_dir and self.cfg.logging):
            if self._extra_sinks:  # injected sinks hear the run even without files of our own
                self.recorder = self.recording.recorder = Recorder(list(self._extra_sinks))
                self.recorder.start(self.metadata())
                self._replay_prefix()
            return
        from twin.core import body as bodymod
        from twin.core.cell.description import URDF
        from twin.core.recorder import SinkContext, make_sink

        ctx = SinkContext(self.run_id, {t.id: t.position for t in self.product.tasks}, URDF,
                          serve=getattr(self.supervisor, "rerun_serve", None), scenery=self.cell.static_boxes(),
                          robot_base=self.product.cell.robot_base,
                          body_radii=bodymod.radii(self.scenario.operator.stature))
        # Each sink joins the recorder as soon as it exists, so whatever was opened gets closed.
        self.recorder = self.recording.recorder = Recorder(list(self._extra_sinks))
        for name in self.cfg.sink_names():
            self.recorder.sinks.append(make_sink(name, self.out_dir, ctx))
        self.can_log = self.link.open_log(self.out_dir / "can.log")
        self.recorder.start(self.metadata())
        self._replay_prefix()

    def _replay_prefix(self) -> None:
        """A fork's sinks first hear what the run it was forked from recorded up to the fork (twin.apps.whatif)."""
        if self.prefix:
            from twin.core.recorder.memory import replay

            replay(self.prefix, self.recorder)

    # Room kept in summary.json from the start, so a disk that fills up still gets a summary marked incomplete.
    SUMMARY_RESERVE = 64 * 1024

    def _reserve_summary(self) -> None:
        placeholder = json.dumps({"run_id": self.run_id, "scenario": self.scenario.name, "finished": False,
                                  "interrupted": True, "incomplete": True, "end_reason": "running"})
        (self.out_dir / "summary.json").write_text(placeholder + " " * (self.SUMMARY_RESERVE - len(placeholder)))

    def _write_summary(self, summary: dict[str, Any]) -> None:
        write_summary(self.out_dir, summary)

    def metadata(self) -> dict[str, dict[str, Any]]:
        cfg = asdict(self.cfg)
        return {
            # The file's name and content hash, never the machine's absolute path.
            "scenario": {"name": self.scenario.name, "file": self.scenario.path.name,
                         "sha256": _content_hash(self.scenario),
                         "toml": json.dumps(self.scenario.raw, sort_keys=True),
                         **_source(self.scenario),
                         "cell": json.dumps(asdict(self.product.cell), sort_keys=True)},
            "config": {"run_id": self.run_id, **{k: json.dumps(v, sort_keys=True) for k, v in cfg.items()}},
            # The body as capsules between /tf frames: enough for any tool to rebuild it and recompute distances.
            "human_body": self._human_body_metadata(),
        }

    def _human_body_metadata(self) -> dict[str, str]:
        from twin.core import body as bodymod
        from twin.core.cell.proximity import robot_capsules

        op = self.scenario.operator
        meta = bodymod.metadata(op.stature, op.handedness_index)
        meta["operator"] = json.dumps({"stance": list(op.stance), "facing_rad": op.facing, "stature_m": op.stature,
                                       "handedness": op.handedness, "reach": op.reach, "peak_speed": op.peak_speed,
                                       "approach_speed": op.approach_speed,
                                       "source": "track" if op.track is not None else "fmu"}, sort_keys=True)
        # The robot's capsules in its link frames (the /tf frames of the links; the screwdriver's is tool0's).
        meta["robot_capsules"] = json.dumps([
            {"name": c.link, "frame": "tool0" if c.body == "screwdriver" else c.body, "a": list(c.a), "b": list(c.b),
             "radius": c.radius} for c in robot_capsules()])
        return meta


def _source(scenario: Scenario) -> dict[str, str]:
    """The scenario file's text, so a what-if can rebuild the run and check it against the hash."""
    try:
        return {"source": Path(scenario.path).read_text()}
    except (OSError, UnicodeDecodeError):
        return {}


def _content_hash(scenario: Scenario) -> str:
    """SHA-256 of the scenario file's bytes (of its canonical JSON when it came from no file)."""

    try:
        data = Path(scenario.path).read_bytes()
    except OSError:
        data = json.dumps(scenario.raw, sort_keys=True).encode()
    return hashlib.sha256(data).hexdigest()


def write_summary(out_dir: Path, summary: dict[str, Any], default=None) -> None:
    """``out_dir/summary.json`` via a temporary file (a reader never sees half of it); on a full disk, a compact
    summary in the room a run reserved at its start. The one writer of summaries: runs and sweep episodes."""
    import os

    from twin.core.runfolder import is_disk_full

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / "summary.json"
    tmp = out_dir / f"summary.json.tmp.{os.getpid()}"
    try:
        tmp.write_text(json.dumps(summary, indent=2, sort_keys=False, default=default))
        tmp.replace(final)
        return
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if not (is_disk_full(exc) and final.exists()):
            raise
    compact = {k: v for k, v in summary.items() if not isinstance(v, (list, dict))}
    compact["incomplete"] = True
    text = json.dumps(compact, default=default).encode()
    if len(text) > final.stat().st_size:
        text = json.dumps({k: summary.get(k) for k in ("run_id", "scenario", "planner", "seed", "end_reason")}
                          | {"incomplete": True, "finished": False}).encode()
    with final.open("r+b") as fh:  # overwrites blocks it already holds: no new space needed
        fh.write(text)
        fh.truncate(len(text))
