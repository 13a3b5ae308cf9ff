"""The virtual screwdriver: a CAN device that loosens screws, reports status, and can be made to fail.

It speaks ``screwdriver.dbc`` on any python-can bus. Two ways to run it:

- **Stepped, in the twin's process** (virtual bus): ``emu.step(t)`` every macro step with the
  simulated time ``t = n*h``. The device integrates its mechanics on a 1 ms tick counter
  (``n_dev = t / 1 ms``) and sends SD_Status every 10 ms (while idle: ``idle_status_period_s``, by default the same), SD_Heartbeat every 100 ms and one
  extra SD_Status at once after each new command; every frame is stamped with ``t``. Nothing
  reads the wall clock, so a seed gives the same frames every run.
- **Its own process**, real time: ``python -m drivers.screwdriver.emulator --bus udp_multicast``
  (what the docker service runs; ``--help`` lists every option). ``run()`` drives the same
  ``step`` from the monotonic clock and answers a command as soon as it arrives.

Which screw the bit sits on: a screwdriver cannot know. In the twin the world tells it out of
band, ``emu.engage(screw_id, condition)`` -- the physical coupling between the MuJoCo cell and
the device, not a CAN message of the real tool. Across processes the same information travels
as the simulation-only frame SD_Engage (0x220, sent by ``ScrewdriverDriver.send_engage``); a job
started with no screw engaged uses ``default_condition`` (``--condition``) and screw key 0.

Device behaviour (what the driver can rely on):

- A command with a new SeqCounter is acted on (FaultReset, then Stop or Start); a repeat with
  the same counter only refreshes the keep-alive. Start is refused while disabled or faulted.
- Faults latch until FaultReset: ``torque_limit`` (torque reached TorqueLimit; the tool stops),
  ``stall`` (spindle below 5 rpm for 200 ms while running), ``timeout`` (job longer than the
  watchdog, default 30 s), ``communication_loss`` (no command for 300 ms while running).

Fault injection (:class:`FaultInjection`, switchable at any time, each with its outcome at the
driver): ``drop_tx``/``drop_rx`` lose frames with a probability (driver retries, job still
done); ``delay_s`` delays every frame the device sends (done, later; over the heartbeat timeout
it becomes communication loss); ``stuck`` hangs the firmware -- the controller keeps repeating
the last status and heartbeat, the alive counter freezes, commands are ignored (driver:
communication_loss, "alive counter frozen"); ``bus_off`` silences the device completely
(driver: communication_loss, "no heartbeat"); ``jam`` blocks the spindle (device: stall);
``slow`` scales the motor speed (a small factor runs into the device watchdog: timeout).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import can
import numpy as np

from drivers.screwdriver import codec
from drivers.screwdriver.bus import (
    BUS_KINDS,
    DEFAULT_CHANNELS,
    DEFAULT_UDP_PORT,
    BusConfigError,
    FrameEndpoint,
    FrameRecord,
    frame_logger,
    open_bus,
)
from drivers.screwdriver.codec import Command, Condition, DeviceState, Direction, Engage, FaultCode
from drivers.screwdriver.loosening import LooseningState, ScrewModel, draw_screw

TICK_S = 0.001
ACCEL_RPM_PER_S = 6000.0  # reaches 340 rpm in under 60 ms
STALL_RPM = 5.0


@dataclass(slots=True)
class FaultInjection:
    """Fault switches; change them at any time, the next step obeys.

    Attributes:
        drop_tx: probability that a frame the device sends is lost.
        drop_rx: probability that a frame sent to the device is lost.
        delay_s: extra latency of every frame the device sends.
        stuck: firmware hang: frozen repeated frames, frozen alive counter, commands ignored.
        bus_off: CAN controller bus-off: the device neither sends nor receives.
        jam: spindle blocked during a job (device reports stall).
        slow: motor speed factor (1 = healthy).
    """

    drop_tx: float = 0.0
    drop_rx: float = 0.0
    delay_s: float = 0.0
    stuck: bool = False
    bus_off: bool = False
    jam: bool = False
    slow: float = 1.0


@dataclass(slots=True)
class EmulatorStats:
    """Frame and job counters of the device."""

    tx: int = 0
    rx: int = 0
    dropped_tx: int = 0
    dropped_rx: int = 0
    bad_frames: int = 0
    own_echo: int = 0
    jobs_started: int = 0
    jobs_done: int = 0
    faults: dict[str, int] = field(default_factory=dict)


@dataclass(slots=True)
class _Job:
    command: Command
    mech: LooseningState
    n_start: int
    target_deg: float
    stall_ticks: int = 0


class ScrewdriverEmulator(FrameEndpoint):
    """The virtual screwdriver on a python-can bus (see the module docstring)."""

    def __init__(
        self,
        bus: can.BusABC,
        *,
        seed: int = 0,
        faults: FaultInjection | None = None,
        status_period_s: float = 0.01,
        idle_status_period_s: float | None = None,
        heartbeat_period_s: float = 0.1,
        command_timeout_s: float = 0.3,
        job_timeout_s: float = 30.0,
        stall_time_s: float = 0.2,
        default_condition: str | Condition = Condition.NORMAL,
        listeners: Sequence[can.Listener] = (),
        record_frames: bool = True,
        channel_name: str = "sd0",
    ) -> None:
        self.bus = bus
        self.seed = int(seed)
        self.faults = faults or FaultInjection()
        self._status_every = max(1, round(status_period_s / TICK_S))
        # While no job runs nothing changes, so a device may report more slowly then (None: same rate).
        idle = status_period_s if idle_status_period_s is None else idle_status_period_s
        self._idle_status_every = max(1, round(idle / TICK_S))
        self._hb_every = max(1, round(heartbeat_period_s / TICK_S))
        self._cmd_timeout_ticks = round(command_timeout_s / TICK_S)
        self._job_timeout_ticks = round(job_timeout_s / TICK_S)
        self._stall_ticks = round(stall_time_s / TICK_S)
        self.default_condition = codec.as_condition(default_condition)
        self.listeners = list(listeners)
        self.record_frames = record_frames
        self.channel_name = channel_name
        self.frames: list[FrameRecord] = []
        self.stats = EmulatorStats()
        # The fault-injection RNG is separate so that switching faults never changes screw draws.
        self._fault_rng = np.random.default_rng([self.seed, 0xFA17])
        self._screws: dict[tuple[int, Condition], ScrewModel] = {}
        self._attempts: dict[int, int] = {}
        self._engaged: tuple[int, Condition] | None = None
        self._seized = False
        self._n = 0  # device ticks integrated so far
        self._last_status_k = -1
        self._last_hb_k = -1
        self._delayed: deque[tuple[float, int, bytes]] = deque()
        self._frozen: dict[int, bytes] = {}
        # Device state.
        self.state = DeviceState.IDLE
        self.fault = FaultCode.NONE
        self.enabled = False
        self.torque_nm = 0.0
        self.speed_rpm = 0.0
        self.angle_deg = 0.0
        self.alive = 0
        self._last_seq: int | None = None
        self._n_last_cmd = 0
        self._job: _Job | None = None

    # ----------------------------------------------------------------- world coupling
    def engage(self, screw_id: str, condition: str | Condition, *, seized: bool = False) -> None:
        """Tell the device which screw the bit now sits on (out of band: the physical world).

        ``seized``: the world decided this attempt meets a screw stuck beyond the tool's torque
        (a hidden chance of failure, 003 Sec. 4.4); its breakaway is then 1.3 x the tool maximum.
        """
        self._engage_key(codec.screw_key(screw_id), codec.as_condition(condition))
        self._seized = seized

    def _engage_key(self, key: int, condition: Condition) -> None:
        self._engaged = (key, condition)

    def screw_model(self, screw_id: str, condition: str | Condition) -> ScrewModel:
        """The drawn properties of a screw (for tests and plots); the same draw a job would use."""
        return self._screw((codec.screw_key(screw_id), codec.as_condition(condition)))

    def _screw(self, ident: tuple[int, Condition]) -> ScrewModel:
        if ident not in self._screws:
            self._screws[ident] = draw_screw(self.seed, ident[0], ident[1])
        return self._screws[ident]

    # ----------------------------------------------------------------- stepping
    def step(self, t: float, first: can.Message | None = None) -> None:
        """Advance to simulated time ``t``: mechanics, received frames, frames due.

        Args:
            t: simulated (or, in :meth:`run`, elapsed wall) time in seconds; never decreases.
            first: a frame already taken from the bus by the caller, handled before the rest.
        """
        n_target = int(t / TICK_S + 1e-6)
        f = self.faults
        if f.stuck and not self._frozen:
            self._freeze()
        if not f.stuck:
            while self._n < n_target and self.state == DeviceState.RUNNING:
                self._n += 1
                self._tick()
        self._n = max(self._n, n_target)  # nothing moves while idle, done, faulted or hung
        msgs = [first] if first is not None else []
        while (m := self.bus.recv(timeout=0)) is not None:
            msgs.append(m)
        if not (f.bus_off or f.stuck):
            for m in msgs:
                self._on_frame(m, t)
        if f.stuck:
            self._emit_frozen(t)
        else:
            self._frozen = {}
            self._emit_due(t)
        self._release_delayed(t)

    def next_due_tick(self) -> int:
        """Device tick at which the next frame is due if no frame arrives meanwhile (a stepped master
        exchanges frames then, not every macro step). While a job runs, a fault is injected or frames
        are held back, that is the next tick."""
        f = self.faults
        if self.state == DeviceState.RUNNING or self._delayed or f.stuck or f.bus_off or f.delay_s > 0:
            return self._n + 1
        every = self._idle_status_every
        return min((self._last_status_k + 1) * every, (self._last_hb_k + 1) * self._hb_every)

    def run(
        self,
        duration_s: float | None = None,
        stop: threading.Event | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """Real-time loop: step on the given clock, answer frames as they arrive, until stopped."""
        t0 = clock()
        while not (stop is not None and stop.is_set()):
            t = clock() - t0
            if duration_s is not None and t >= duration_s:
                break
            wait = max(0.0, (self._n + 1) * TICK_S - t)
            msg = self.bus.recv(timeout=wait)
            self.step(max(clock() - t0, t), first=msg)

    # ----------------------------------------------------------------- mechanics
    def _tick(self) -> None:
        job = self._job
        if job is None or self.state != DeviceState.RUNNING:
            return
        n, cmd = self._n, job.command
        if n - self._n_last_cmd > self._cmd_timeout_ticks:
            self._set_fault(FaultCode.COMMUNICATION_LOSS)
            return
        if n - job.n_start > self._job_timeout_ticks:
            self._set_fault(FaultCode.TIMEOUT)
            return
        if self.faults.jam:
            self.speed_rpm = 0.0
        else:
            target = cmd.speed_rpm * max(0.0, self.faults.slow)
            self.speed_rpm = min(target, self.speed_rpm + ACCEL_RPM_PER_S * TICK_S)
            torque = job.mech.advance(self.speed_rpm / 60.0 * 360.0 * TICK_S)
            self.angle_deg = job.mech.theta_deg
            if torque >= cmd.torque_limit_nm:
                self.torque_nm = cmd.torque_limit_nm
                self._set_fault(FaultCode.TORQUE_LIMIT)
                return
            self.torque_nm = torque
            if job.mech.broken and job.mech.released_deg >= job.target_deg:
                self._finish()
                return
        if self.speed_rpm < STALL_RPM and n - job.n_start > 1:
            job.stall_ticks += 1
            if job.stall_ticks >= self._stall_ticks:
                self._set_fault(FaultCode.STALL)
        else:
            job.stall_ticks = 0

    def _finish(self) -> None:
        self.state = DeviceState.DONE
        self.speed_rpm = 0.0
        self.torque_nm = 0.0
        self.stats.jobs_done += 1
        self._engaged = None  # the screw is out; the next one must be engaged again

    def _set_fault(self, code: FaultCode) -> None:
        self.state = DeviceState.FAULT
        self.fault = code
        self.speed_rpm = 0.0
        self.stats.faults[code.name.lower()] = self.stats.faults.get(code.name.lower(), 0) + 1

    def _start(self, cmd: Command) -> None:
        ident = self._engaged or (0, self.default_condition)
        screw = self._screw(ident)
        if self._seized:
            screw = replace(screw, breakaway_nm=1.3 * codec.TORQUE_MAX_NM, running_nm=0.4 * codec.TORQUE_MAX_NM)
            self._seized = False
        attempt = self._attempts.get(ident[0], 0)
        self._attempts[ident[0]] = attempt + 1
        rng = np.random.default_rng([self.seed, ident[0], attempt, 0x7E57])
        mech = LooseningState(screw=screw, rng=rng)
        if cmd.direction == Direction.TIGHTEN:
            # Tightening is not modelled beyond running torque: the thread is taken as free.
            mech.broken = True
        self._job = _Job(command=cmd, mech=mech, n_start=self._n, target_deg=cmd.release_angle_deg)
        self.state = DeviceState.RUNNING
        self.fault = FaultCode.NONE
        self.torque_nm = self.speed_rpm = self.angle_deg = 0.0
        self.stats.jobs_started += 1

    # ----------------------------------------------------------------- frames in
    def _on_frame(self, msg: can.Message, t: float) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            self.stats.bad_frames += 1
            return
        if msg.arbitration_id in (codec.STATUS_ID, codec.HEARTBEAT_ID):
            self.stats.own_echo += 1  # udp_multicast loops our own frames back
            return
        if self.faults.drop_rx > 0 and self._fault_rng.random() < self.faults.drop_rx:
            self.stats.dropped_rx += 1
            return
        data = bytes(msg.data)
        self._record(FrameRecord(t, msg.arbitration_id, data, "rx"))
        try:
            m = codec.decode(msg.arbitration_id, data)
        except codec.CodecError:
            self.stats.bad_frames += 1
            return
        self.stats.rx += 1
        if isinstance(m, Engage):
            self._engage_key(m.screw_key, m.condition)
        elif isinstance(m, Command):
            self._on_command(m, t)

    def _on_command(self, cmd: Command, t: float) -> None:
        self._n_last_cmd = self._n
        new = cmd.seq != self._last_seq
        self.enabled = cmd.enable
        if not new:
            return
        self._last_seq = cmd.seq
        if cmd.fault_reset and self.state == DeviceState.FAULT:
            self.state, self.fault = DeviceState.IDLE, FaultCode.NONE
        if cmd.stop or (not cmd.enable and self.state == DeviceState.RUNNING):
            if self.state != DeviceState.FAULT:
                self.state = DeviceState.IDLE
            self.speed_rpm = self.torque_nm = 0.0
            self._job = None
        elif cmd.start and cmd.enable and self.state != DeviceState.FAULT:
            self._start(cmd)
        self._send_status(t)

    # ----------------------------------------------------------------- frames out
    def _status_bytes(self) -> bytes:
        return codec.encode_status(
            state=self.state,
            fault=self.fault,
            enabled=self.enabled,
            torque_nm=round(min(max(self.torque_nm, 0.0), 6.0), 3),
            speed_rpm=round(min(max(self.speed_rpm, 0.0), 400.0), 1),
            angle_deg=float(min(round(self.angle_deg), 65535)),
            seq_echo=self._last_seq if self._last_seq is not None else 0,
        )[1]

    def _send_status(self, t: float) -> None:
        self._send(codec.STATUS_ID, self._status_bytes(), t)

    def _emit_due(self, t: float) -> None:
        every = self._status_every if self.state == DeviceState.RUNNING else self._idle_status_every
        k = self._n // every
        if k != self._last_status_k:
            self._last_status_k = k
            self._send_status(t)
        k = self._n // self._hb_every
        if k != self._last_hb_k:
            self._last_hb_k = k
            self.alive = (self.alive + 1) & 0xFF
            self._send(codec.HEARTBEAT_ID, codec.encode_heartbeat(alive=self.alive, state=self.state)[1], t)

    def _freeze(self) -> None:
        self._frozen = {
            codec.STATUS_ID: self._status_bytes(),
            codec.HEARTBEAT_ID: codec.encode_heartbeat(alive=self.alive, state=self.state)[1],
        }

    def _emit_frozen(self, t: float) -> None:
        k = self._n // self._status_every
        if k != self._last_status_k:
            self._last_status_k = k
            self._send(codec.STATUS_ID, self._frozen[codec.STATUS_ID], t)
        k = self._n // self._hb_every
        if k != self._last_hb_k:
            self._last_hb_k = k
            self._send(codec.HEARTBEAT_ID, self._frozen[codec.HEARTBEAT_ID], t)

    def _send(self, frame_id: int, data: bytes, t: float) -> None:
        f = self.faults
        if f.bus_off:
            return
        if f.drop_tx > 0 and self._fault_rng.random() < f.drop_tx:
            self.stats.dropped_tx += 1
            return
        if f.delay_s > 0:
            self._delayed.append((t + f.delay_s, frame_id, data))
            return
        self._transmit(frame_id, data, t)

    def _release_delayed(self, t: float) -> None:
        while self._delayed and self._delayed[0][0] <= t + 1e-9:
            _, frame_id, data = self._delayed.popleft()
            if not self.faults.bus_off:
                self._transmit(frame_id, data, t)

    def _transmit(self, frame_id: int, data: bytes, t: float) -> None:
        if self._send_frame(frame_id, data, t):
            self.stats.tx += 1
        else:
            self.stats.dropped_tx += 1


# --------------------------------------------------------------------------- process entry point
_EPILOG = """\
In its own process the emulator runs in real time on the monotonic clock: mechanics on a 1 ms
tick, SD_Status every --status-period while a job runs (--idle-status-period otherwise) and at once after each new command, SD_Heartbeat every
--heartbeat-period. Which screw the bit sits on comes from SD_Engage frames (id 0x220, sent by
ScrewdriverDriver.send_engage); a job started with no screw engaged uses --condition.

Timed fault switches (--stuck-after, --bus-off-after, --jam-after) turn a fault on that many
seconds after start, for scripted failure runs.

Exit: status 0 after --duration, on SIGINT or on SIGTERM; 2 on bad options or a bus that
cannot be opened (one line on stderr). A line "emulator ready ..." on stderr tells when it listens.

Example (cross-process, in a network namespace where 239.0.0.0/8 routes to lo):
  python -m drivers.screwdriver.emulator --bus udp_multicast --channel 239.74.163.2 \\
      --seed 3 --condition normal --duration 60 --log can.log
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _probability(text: str) -> float:
    v = float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is not a probability in [0, 1]")
    return v


def _nonneg(text: str) -> float:
    v = float(text)
    if not (math.isfinite(v) and v >= 0.0):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number >= 0")
    return v


def _positive(text: str) -> float:
    v = _nonneg(text)
    if v == 0.0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``python -m drivers.screwdriver.emulator``."""
    p = _Parser(
        prog="python -m drivers.screwdriver.emulator",
        description="Virtual CAN screwdriver (screwdriver.dbc): loosens screws, reports status, can fail on request.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    b = p.add_argument_group("bus")
    b.add_argument(
        "--bus", choices=BUS_KINDS, default="udp_multicast", help="python-can interface (default: %(default)s)"
    )
    b.add_argument(
        "--channel",
        default=None,
        help="virtual channel, IPv4 multicast group or socketcan interface "
        f"(defaults: {', '.join(f'{k} {v}' for k, v in DEFAULT_CHANNELS.items())})",
    )
    b.add_argument(
        "--port", type=int, default=DEFAULT_UDP_PORT, help="UDP port for udp_multicast (default: %(default)s)"
    )
    d = p.add_argument_group("device")
    d.add_argument("--seed", type=int, default=0, help="seed of screw draws and fault RNG (default: %(default)s)")
    d.add_argument(
        "--condition",
        choices=("normal", "rusted"),
        default="normal",
        help="condition of a screw no SD_Engage frame named (default: %(default)s)",
    )
    d.add_argument(
        "--status-period", type=_positive, default=0.01, metavar="S", help="SD_Status period, s (default: %(default)s)"
    )
    d.add_argument(
        "--idle-status-period", type=_positive, default=None, metavar="S",
        help="SD_Status period while no job runs, s (default: the --status-period)",
    )
    d.add_argument(
        "--heartbeat-period",
        type=_positive,
        default=0.1,
        metavar="S",
        help="SD_Heartbeat period, s (default: %(default)s)",
    )
    d.add_argument(
        "--command-timeout",
        type=_positive,
        default=0.3,
        metavar="S",
        help="keep-alive timeout while running, s (default: %(default)s)",
    )
    d.add_argument(
        "--job-timeout", type=_positive, default=30.0, metavar="S", help="job watchdog, s (default: %(default)s)"
    )
    f = p.add_argument_group("fault injection")
    f.add_argument("--drop-tx", type=_probability, default=0.0, metavar="P", help="probability a sent frame is lost")
    f.add_argument(
        "--drop-rx", type=_probability, default=0.0, metavar="P", help="probability a received frame is lost"
    )
    f.add_argument("--delay", type=_nonneg, default=0.0, metavar="S", help="extra latency of every sent frame, s")
    f.add_argument("--jam", action="store_true", help="spindle blocked from the start (jobs end in stall)")
    f.add_argument("--slow", type=_nonneg, default=1.0, metavar="F", help="motor speed factor (default: %(default)s)")
    f.add_argument(
        "--stuck-after", type=_nonneg, default=None, metavar="S", help="hang the firmware S seconds after start"
    )
    f.add_argument("--bus-off-after", type=_nonneg, default=None, metavar="S", help="go bus-off S seconds after start")
    f.add_argument(
        "--jam-after", type=_nonneg, default=None, metavar="S", help="block the spindle S seconds after start"
    )
    r = p.add_argument_group("run")
    r.add_argument(
        "--duration",
        type=_positive,
        default=None,
        metavar="S",
        help="exit after S seconds (default: run until signalled)",
    )
    r.add_argument(
        "--log",
        action="append",
        default=[],
        metavar="PATH",
        help="write every frame (.log candump, .asc Vector); repeatable",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the emulator process; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        bus = (
            open_bus(args.bus, args.channel, port=args.port)
            if args.bus == "udp_multicast"
            else open_bus(args.bus, args.channel)
        )
    except BusConfigError as exc:
        sys.stderr.write(f"emulator: {exc}\n")
        return 2
    listeners: list[can.Listener] = []
    try:
        for path in args.log:
            listeners.append(frame_logger(path))
    except (OSError, ValueError) as exc:
        sys.stderr.write(f"emulator: --log {path}: {exc}\n")
        bus.shutdown()
        return 2
    faults = FaultInjection(
        drop_tx=args.drop_tx, drop_rx=args.drop_rx, delay_s=args.delay, jam=args.jam, slow=args.slow
    )
    emu = ScrewdriverEmulator(
        bus,
        seed=args.seed,
        faults=faults,
        status_period_s=args.status_period,
        idle_status_period_s=args.idle_status_period,
        heartbeat_period_s=args.heartbeat_period,
        command_timeout_s=args.command_timeout,
        job_timeout_s=args.job_timeout,
        default_condition=args.condition,
        listeners=listeners,
        record_frames=False,
        channel_name=str(args.channel or DEFAULT_CHANNELS[args.bus]),
    )
    stop = threading.Event()

    def _on_signal(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    timers = []
    for after, name in ((args.stuck_after, "stuck"), (args.bus_off_after, "bus_off"), (args.jam_after, "jam")):
        if after is not None:
            timer = threading.Timer(after, setattr, (faults, name, True))
            timer.daemon = True
            timer.start()
            timers.append(timer)
    channel = args.channel or DEFAULT_CHANNELS[args.bus]
    sys.stderr.write(f"emulator ready on {args.bus}:{channel} seed {args.seed}\n")
    sys.stderr.flush()
    try:
        emu.run(duration_s=args.duration, stop=stop)
    finally:
        for timer in timers:
            timer.cancel()
        for listener in listeners:
            listener.stop()
        bus.shutdown()
    s = emu.stats
    sys.stderr.write(
        f"emulator stopped: {s.tx} frames sent, {s.rx} received, {s.jobs_done}/{s.jobs_started} jobs done\n"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
