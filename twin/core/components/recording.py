"""The ``recording`` component: what goes to the sinks, and when.

/tf, /scene and /kpi at ``frame_every`` macro steps (20 Hz), /human at ``human_every`` (10 Hz), but
only while what they show changes: a frame is written on the first frame step after a change, so a
viewer latches the last one through a quiet stretch. Lock-step writes /human at every tick. Events
and CAN frames are written as they happen.
"""

from __future__ import annotations

import math
from typing import Any

from twin.core import events as ev
from twin.core.components.clock import clock
from twin.core.context import run_state


@run_state("dirty", "human_logged")
class RecordingComponent:
    def __init__(self, recorder, cfg, extra_sinks=()):
        self.recorder = recorder
        self.extra_sinks = list(extra_sinks)  # injected sinks, checked by the diagram before the logs open
        self.frame_every = cfg.frame_every
        self.human_every = cfg.human_every
        self.lockstep = cfg.lockstep
        self.dirty = True  # something the frames show changed since the last frame
        self.human_logged = None  # the FMU outputs last written to /human
        self.u = None  # what it records, wired by the diagram (bind)

    def bind(self, u, send) -> None:  # noqa: ARG002 - the recorder sends nothing on
        self.u = u

    @property
    def sinks(self) -> list:
        return list(self.recorder.sinks) if self.recorder is not None else self.extra_sinks

    @property
    def on(self) -> bool:
        return self.recorder is not None

    def event(self, t: float, record: ev.Record) -> None:
        if self.recorder is not None:
            self.recorder.event(t, record)

    def after_step(self, n: int, h: float) -> None:
        """Macro step ``n`` ran: its CAN frames, and a frame and /human sample on their ticks."""
        self.dirty = True
        self.after_skip(n, 1, h)

    def after_skip(self, n: int, k: int, h: float) -> None:
        """Steps ``n .. n + k - 1`` ran or were skipped: the CAN frames exchanged meanwhile, and one frame (and
        /human sample) on the first tick in the stretch if the last change is not on record yet (lock-step, which
        never skips, writes /human at every tick)."""
        rec = self.recorder
        if rec is None:
            return
        u = self.u
        for f in u.frames():
            rec.can(f)
        hout = u.outputs()
        fe = self.frame_every
        first = ((n + 1 + fe - 1) // fe) * fe  # first frame step in (n, n + k]
        if self.dirty and first <= n + k:
            self._frame(clock(first, h), hout)
            self.dirty = False
        he = self.human_every
        first = ((n + 1 + he - 1) // he) * he
        if first <= n + k and (self.lockstep or hout != self.human_logged):
            rec.human(clock(first, h), u.record(hout))
            self.human_logged = hout

    def _frame(self, t: float, hout) -> None:
        u = self.u
        status = u.status()
        tcp, v_r = u.tcp(), u.tcp_speed()
        sr = u.safety_range()
        cl = u.closest_pair()
        hand = u.hand()
        hand_sep = math.dist(hand, tcp)
        # Arrays go straight through: the sinks read them element-wise (np.float64 is a float).
        self.recorder.frame(ev.Frame(
            t=t, q=u.joints(), link_poses=u.link_poses(), tcp=tcp, tcp_speed=v_r,
            hand=hand, hand_speed=hout.hand_speed_now, safety_range=sr, separation=status.separation,
            protective_distance=status.stop_distance, speed_override=status.override, human_state=hout.state,
            robot_phase=u.phase(), task_states=u.tasks().task_state, body=u.body(),
            closest=None if cl is None else (cl.p_human, cl.p_robot, cl.human_part, cl.robot_link),
            hand_separation=hand_sep,
        ))
        self.recorder.kpi(t, self.kpi(hout, v_r, status, hand_sep))

    def kpi(self, hout, v_r: float, status, hand_sep: float) -> dict[str, Any]:
        """The /kpi sample: the whole-body separation and its pair, the hand-only figures beside them."""
        sep = self.u.separation()
        return {"separation_m": status.separation, "closest_human_part": status.human_part,
                "closest_robot_link": status.robot_link,
                "closest_approach_speed": None if sep is None else round(sep.v_h, 6),
                "closest_robot_speed": None if sep is None else round(sep.v_r, 6),
                "hand_separation_m": hand_sep, "hand_to_robot_m": status.hand_separation,
                "hand_stop_distance_m": status.hand_stop_distance,
                "protective_distance_m": status.protective_distance,
                "stop_distance_m": status.stop_distance, "safety_range_m": self.u.safety_range(),
                "speed_override": status.override, "tcp_speed": v_r, "hand_speed": hout.hand_speed_now,
                "stopped": status.stopped,
                "contact": None if status.contact is None else status.contact._asdict()}
