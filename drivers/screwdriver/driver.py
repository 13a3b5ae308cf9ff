"""Screwdriver driver: unscrew over CAN, with timeouts, retries and heartbeat supervision.

Two APIs over one state machine:

- **Stepped** (the twin): ``h = drv.begin_unscrew(screw_id, torque_limit, turns, t)`` sends the
  start command at simulated time ``t``; the twin calls ``drv.step(t)`` every macro step with
  ``t = n*h``; ``h.outcome`` is ``None`` until the job ends. ``step`` never blocks (it reads the
  bus with timeout 0) and every frame is stamped with the ``t`` of the step that sent or read
  it, so a run is a pure function of its inputs and seed.
- **Blocking** (scripts, cross-process): ``drv.unscrew(...)`` loops ``recv``/``step`` on an
  injectable clock (default ``time.monotonic``) until the outcome or a hard deadline. It first
  listens up to ``hello_timeout_s`` for a status, so that a driver started against a device
  that outlived an earlier driver never reuses the counter the device last accepted.

Protocol (see ``screwdriver.dbc``): the start command carries a fresh SeqCounter and is repeated
every ``command_period_s`` (50 ms) while the job runs -- the repeat is both the retry for a lost
frame and the keep-alive the device requires. The job is acknowledged by the first SD_Status
echoing its counter; without one within ``ack_timeout_s`` the driver gives up with
``communication_loss``. Heartbeats must keep arriving with an advancing alive counter; after
``heartbeat_timeout_s`` (350 ms, 3.5 heartbeat periods) without one the job fails with
``communication_loss``. A job that has not ended by its deadline (twice the nominal time at the
commanded speed plus 2 s, or ``max_duration_s``) fails with ``timeout`` and a stop is sent.

Outcomes: ``done`` with the torque trace summary (peak torque, turns, duration), or ``failed``
with a :class:`~drivers.screwdriver.codec.FaultCode` -- the device's (``torque_limit``,
``stall``, ``timeout``, ``communication_loss``) or the driver's own (``timeout``,
``communication_loss``) -- and a detail line.

Bad frames (unknown id, wrong length, out-of-range value) are counted in :attr:`stats` and
skipped; the driver keeps going.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import can

from drivers.screwdriver import codec
from drivers.screwdriver.bus import AttachedLog, FrameEndpoint, FrameRecord, frame_logger, open_bus
from drivers.screwdriver.codec import (
    Condition,
    DeviceState,
    Direction,
    FaultCode,
    Heartbeat,
    Status,
)

__all__ = ["DriverStats", "JobOutcome", "ScrewdriverDriver", "UnscrewHandle", "open_bus"]

DEFAULT_SPEED_RPM = 200.0
DEFAULT_TURNS = 6.0  # M4 x 0.7 through about 4 mm of thread


@dataclass(frozen=True, slots=True)
class JobOutcome:
    """How one unscrew ended.

    Attributes:
        screw_id: the screw.
        status: ``"done"`` or ``"failed"``.
        fault: ``FaultCode.NONE`` when done, else what ended it.
        detail: one line saying why (who detected it).
        peak_torque_nm: highest torque in the status trace.
        turns: spindle turns at the end (angle / 360).
        duration_s: from the start command to the end, simulated seconds.
        retries: command repeats sent before the device acknowledged.
    """

    screw_id: str
    status: Literal["done", "failed"]
    fault: FaultCode
    detail: str
    peak_torque_nm: float
    turns: float
    duration_s: float
    retries: int

    @property
    def ok(self) -> bool:
        """True when the screw is out."""
        return self.status == "done"


@dataclass(slots=True)
class UnscrewHandle:
    """A running job; ``outcome`` is ``None`` until it ends."""

    screw_id: str
    seq: int
    t_begin: float
    deadline: float
    command: dict
    outcome: JobOutcome | None = None
    acked: bool = False
    sends: int = 0
    retries: int = 0
    t_last_send: float = -math.inf
    peak_torque_nm: float = 0.0
    angle_deg: float = 0.0
    trace: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, torque, speed, angle


@dataclass(slots=True)
class DriverStats:
    """Frame counters of the driver."""

    tx: int = 0
    rx: int = 0
    own_echo: int = 0
    unknown_id: int = 0
    wrong_length: int = 0
    out_of_range: int = 0
    other_frames: int = 0
    retries: int = 0
    heartbeat_losses: int = 0
    send_errors: int = 0

    @property
    def bad_frames(self) -> int:
        """Frames refused by the codec."""
        return self.unknown_id + self.wrong_length + self.out_of_range

    # Mapping protocol, so that ``dict(driver.stats)`` gives the counters (for summaries).
    def keys(self) -> tuple[str, ...]:
        return (*self.__slots__, "bad_frames")

    def __getitem__(self, key: str) -> int:
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)


class ScrewdriverDriver(FrameEndpoint):
    """The cobot's side of the screwdriver protocol on a python-can bus.

    Args:
        bus: any python-can bus (see :func:`~drivers.screwdriver.bus.open_bus`).
        command_period_s: repeat period of the running job's command (retry and keep-alive).
        ack_timeout_s: give up on a start no status has echoed within this time.
        heartbeat_timeout_s: longest gap between advancing heartbeats during a job.
        max_duration_s: job deadline; default twice the nominal time plus 2 s.
        hello_timeout_s: the blocking :meth:`unscrew` first waits this long for a status, to
            learn the counter a long-lived device last saw.
        listeners: python-can listeners (e.g. :func:`~drivers.screwdriver.bus.frame_logger`)
            called with every frame, stamped with the driver's time.
        record_frames: keep every frame in :attr:`frames` (the twin's MCAP ``/can`` source).
        channel_name: channel written into log lines.
    """

    def __init__(
        self,
        bus: can.BusABC,
        *,
        command_period_s: float = 0.05,
        ack_timeout_s: float = 0.25,
        heartbeat_timeout_s: float = 0.35,
        max_duration_s: float | None = None,
        hello_timeout_s: float = 0.1,
        listeners: Sequence[can.Listener] = (),
        record_frames: bool = True,
        channel_name: str = "sd0",
    ) -> None:
        self.bus = bus
        self.command_period_s = command_period_s
        self.ack_timeout_s = ack_timeout_s
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.max_duration_s = max_duration_s
        self.hello_timeout_s = hello_timeout_s
        self.listeners = list(listeners)
        self.record_frames = record_frames
        self.channel_name = channel_name
        self.frames: list[FrameRecord] = []
        self.stats = DriverStats()
        self.last_status: Status | None = None
        self.last_heartbeat: Heartbeat | None = None
        self._seq = 0
        self._job: UnscrewHandle | None = None
        self._t_alive: float | None = None  # last time the alive counter advanced
        self._t_any_heartbeat: float | None = None
        self._ping_seq: int | None = None
        self._ping_reply = False
        self._drained = 0
        self.tx_count = 0  # frames handed to the bus; a change tells a stepped master a frame is in flight

    # ----------------------------------------------------------------- logs
    def drain_log(self) -> list[FrameRecord]:
        """Frames recorded since the last call (for the twin's MCAP ``/can`` topic)."""
        new = self.frames[self._drained :]
        self._drained = len(self.frames)
        return new

    def open_log(self, path: str | Path) -> AttachedLog:
        """Write every frame from now on to ``path`` (``.log`` candump, ``.asc``); ``close()`` it."""
        return AttachedLog(frame_logger(path), self.listeners)

    # ----------------------------------------------------------------- public, stepped
    @property
    def busy(self) -> bool:
        """True while a job is running."""
        return self._job is not None and self._job.outcome is None

    def begin_unscrew(
        self,
        screw_id: str,
        torque_limit: float = codec.TORQUE_MAX_NM,
        turns: float = DEFAULT_TURNS,
        t: float = 0.0,
        *,
        speed_rpm: float = DEFAULT_SPEED_RPM,
    ) -> UnscrewHandle:
        """Start loosening a screw at simulated time ``t``; returns the job's handle.

        Raises:
            RuntimeError: a job is still running.
            drivers.screwdriver.codec.OutOfRange: torque, speed or turns outside the tool's range.
        """
        if self.busy:
            raise RuntimeError(f"screwdriver busy with {self._job.screw_id}")  # type: ignore[union-attr]
        command = dict(
            enable=True,
            direction=Direction.LOOSEN,
            start=True,
            fault_reset=self.last_status is None or self.last_status.state == DeviceState.FAULT,
            torque_limit_nm=float(torque_limit),
            speed_rpm=float(speed_rpm),
            release_angle_deg=round(float(turns) * 360.0),
        )
        codec.encode_command(seq=0, **command)  # refuse bad values before any state changes
        seq = command["seq"] = self._next_seq()
        nominal = turns / max(speed_rpm, 1e-6) * 60.0
        limit = self.max_duration_s if self.max_duration_s is not None else 2.0 * nominal + 2.0
        job = UnscrewHandle(screw_id=screw_id, seq=seq, t_begin=t, deadline=t + limit, command=command)
        self._job = job
        # Heartbeat supervision runs during jobs; its clock restarts (at the latest) at each start.
        self._t_alive = t if self._t_alive is None else max(self._t_alive, t)
        self._send_command(job, t)
        return job

    def step(self, t: float) -> None:
        """Send and receive everything due at simulated time ``t``; never blocks."""
        while (msg := self.bus.recv(timeout=0)) is not None:
            self._on_frame(msg, t)
        self._supervise(t)

    def send_engage(self, screw_id: str, condition: str | Condition, t: float = 0.0) -> None:
        """Simulation only: tell a remote emulator which screw the bit sits on (SD_Engage)."""
        frame_id, data = codec.encode_engage(
            screw_key=codec.screw_key(screw_id), condition=codec.as_condition(condition)
        )
        self._transmit(frame_id, data, t)

    def stop(self, t: float) -> None:
        """Stop the spindle now (a new command with Stop set); a running job fails."""
        if self.busy:
            self._finish(self._job, "failed", FaultCode.NONE, "stopped by the cobot", t)  # type: ignore[arg-type]
        self._send_stop(t)

    # ----------------------------------------------------------------- public, blocking
    def unscrew(
        self,
        screw_id: str,
        torque_limit: float = codec.TORQUE_MAX_NM,
        turns: float = DEFAULT_TURNS,
        *,
        speed_rpm: float = DEFAULT_SPEED_RPM,
        clock: Callable[[], float] = time.monotonic,
        deadline_s: float | None = None,
        poll_s: float = 0.002,
        tick: Callable[[float], None] | None = None,
    ) -> JobOutcome:
        """Unscrew and wait for the outcome; never blocks past the hard deadline.

        Args:
            screw_id: the screw.
            torque_limit: Nm, 0.15-5.
            turns: turns to release after breakaway.
            speed_rpm: 0-340.
            clock: time source in seconds (default monotonic wall clock; a simulated clock works).
            deadline_s: hard limit from the start, in ``clock`` seconds (default: job deadline + 1 s).
            poll_s: longest real wait for one frame between steps.
            tick: called with ``t`` after every step (e.g. to step an in-process emulator).
        """
        t = clock()
        t_hello = t
        while self.last_status is None and t - t_hello < self.hello_timeout_s:
            # Learn the device's last SeqEcho before choosing a counter (see _next_seq).
            msg = self.bus.recv(timeout=poll_s)
            t = clock()
            if msg is not None:
                self._on_frame(msg, t)
            if tick is not None:
                tick(t)
        job = self.begin_unscrew(screw_id, torque_limit, turns, t, speed_rpm=speed_rpm)
        hard = t + (deadline_s if deadline_s is not None else job.deadline - job.t_begin + 1.0)
        while job.outcome is None:
            msg = self.bus.recv(timeout=poll_s)
            t = clock()
            if msg is not None:
                self._on_frame(msg, t)
            self.step(t)
            if tick is not None:
                tick(t)
            if job.outcome is None and t >= hard:
                self._finish(job, "failed", FaultCode.TIMEOUT, "hard deadline of the blocking call", t)
                self._send_stop(t)
        return job.outcome

    def wait_for_heartbeat(self, timeout_s: float = 10.0,
                           clock: Callable[[], float] = time.perf_counter) -> float | None:
        """Block until the device's heartbeat (or a status) arrives; seconds waited, or None after ``timeout_s``.

        For a device that runs as its own process: the twin calls it before its first step so that a
        missing emulator is one clear refusal instead of minutes of failed jobs.
        """
        t0 = clock()
        while True:
            left = timeout_s - (clock() - t0)
            if left <= 0:
                return None
            msg = self.bus.recv(timeout=min(left, 0.1))
            if msg is None:
                continue
            before = (self.last_heartbeat, self.last_status)
            self._on_frame(msg, 0.0)
            self._drained = len(self.frames)  # frames of the wait are not part of any run's log
            if (self.last_heartbeat, self.last_status) != before:
                return clock() - t0

    def ping(self, timeout_s: float = 0.5, clock: Callable[[], float] = time.perf_counter) -> float | None:
        """One request/response round trip (a command without Start/Stop); seconds, or None on timeout."""
        seq = self._next_seq()
        frame_id, data = codec.encode_command(seq=seq, enable=True)
        self._ping_seq, self._ping_reply = seq, False
        t0 = clock()
        self._transmit(frame_id, data, t0)
        while not self._ping_reply:
            left = timeout_s - (clock() - t0)
            if left <= 0:
                return None
            msg = self.bus.recv(timeout=left)
            if msg is not None:
                self._on_frame(msg, clock())
        return clock() - t0

    # ----------------------------------------------------------------- internals
    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        if self.last_status is not None and self._seq == self.last_status.seq_echo:
            # A device that outlived an earlier driver still holds this counter: it would take
            # the command for a repeat and answer with the old job's state. Skip it.
            self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _send_command(self, job: UnscrewHandle, t: float) -> None:
        frame_id, data = codec.encode_command(**job.command)
        if job.sends and not job.acked:
            self.stats.retries += 1
            job.retries += 1
        job.sends += 1
        job.t_last_send = t
        self._transmit(frame_id, data, t)

    def _send_stop(self, t: float) -> None:
        frame_id, data = codec.encode_command(seq=self._next_seq(), enable=True, stop=True)
        self._transmit(frame_id, data, t)

    def exchange_due(self, tx_seen: int) -> bool:
        """A stepped master must exchange frames now: a job runs (its command repeat and supervision are
        on the 10 ms grid) or a frame went out since the master saw ``tx_count == tx_seen``."""
        return self.busy or self.tx_count != tx_seen

    def _transmit(self, frame_id: int, data: bytes, t: float) -> None:
        self.tx_count += 1
        if self._send_frame(frame_id, data, t):
            self.stats.tx += 1
        else:
            self.stats.send_errors += 1

    def _on_frame(self, msg: can.Message, t: float) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            self.stats.other_frames += 1
            return
        if msg.arbitration_id in (codec.COMMAND_ID, codec.ENGAGE_ID):
            self.stats.own_echo += 1  # udp_multicast loops our own frames back
            return
        data = bytes(msg.data)
        self._record(FrameRecord(t, msg.arbitration_id, data, "rx"))
        try:
            m = codec.decode(msg.arbitration_id, data)
        except codec.UnknownFrameId:
            self.stats.unknown_id += 1
            return
        except codec.WrongLength:
            self.stats.wrong_length += 1
            return
        except codec.OutOfRange:
            self.stats.out_of_range += 1
            return
        self.stats.rx += 1
        if isinstance(m, Heartbeat):
            if self.last_heartbeat is None or m.alive != self.last_heartbeat.alive:
                self._t_alive = t
            self._t_any_heartbeat = t
            self.last_heartbeat = m
        elif isinstance(m, Status):
            self.last_status = m
            if self._ping_seq is not None and m.seq_echo == self._ping_seq:
                self._ping_reply = True
            self._on_status(m, t)

    def _on_status(self, s: Status, t: float) -> None:
        job = self._job
        if job is None or job.outcome is not None or s.seq_echo != job.seq:
            return
        job.acked = True
        job.trace.append((t, s.torque_nm, s.speed_rpm, s.angle_deg))
        job.peak_torque_nm = max(job.peak_torque_nm, s.torque_nm)
        job.angle_deg = s.angle_deg
        if s.state == DeviceState.DONE:
            self._finish(job, "done", FaultCode.NONE, "screw released", t)
        elif s.state == DeviceState.FAULT:
            self._finish(job, "failed", s.fault, f"device fault {s.fault.name.lower()}", t)
        elif s.state == DeviceState.IDLE:
            self._finish(job, "failed", FaultCode.NONE, "device refused the start (disabled?)", t)

    def _supervise(self, t: float) -> None:
        job = self._job
        if job is None or job.outcome is not None:
            return
        if self._t_alive is not None and t - self._t_alive > self.heartbeat_timeout_s:
            self.stats.heartbeat_losses += 1
            frozen = self._t_any_heartbeat is not None and t - self._t_any_heartbeat <= self.heartbeat_timeout_s
            why = "heartbeat alive counter frozen" if frozen else "no heartbeat"
            self._finish(job, "failed", FaultCode.COMMUNICATION_LOSS, f"{why} for {self.heartbeat_timeout_s:g} s", t)
            return
        if not job.acked and t - job.t_begin > self.ack_timeout_s:
            self._finish(
                job, "failed", FaultCode.COMMUNICATION_LOSS, f"start not acknowledged after {job.sends} sends", t
            )
            return
        if t >= job.deadline:
            self._finish(job, "failed", FaultCode.TIMEOUT, "job deadline passed (driver)", t)
            self._send_stop(t)
            return
        if t - job.t_last_send >= self.command_period_s - 1e-9:
            self._send_command(job, t)

    def _finish(
        self, job: UnscrewHandle, status: Literal["done", "failed"], fault: FaultCode, detail: str, t: float
    ) -> None:
        job.outcome = JobOutcome(
            screw_id=job.screw_id,
            status=status,
            fault=fault,
            detail=detail,
            peak_torque_nm=job.peak_torque_nm,
            turns=job.angle_deg / 360.0,
            duration_s=round(t - job.t_begin, 9),
            retries=job.retries,
        )
