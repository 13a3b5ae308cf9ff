"""Frame codec for the screwdriver's CAN messages, as pure functions over ``screwdriver.dbc``.

Messages (classic CAN 2.0A, 11-bit ids, Intel byte order; full text in the DBC comments):

=============  ======  ===  =========================================================================
message        id      DLC  signals (range, resolution)
=============  ======  ===  =========================================================================
SD_Command     0x200   8    Enable, Direction (0 loosen / 1 tighten), Start, Stop, FaultReset (bits);
                            TorqueLimit 0.15..5 Nm / 0.001; Speed 0..340 rpm / 0.1;
                            ReleaseAngle 0..18000 deg / 1; SeqCounter 0..255
SD_Status      0x210   8    State (idle/running/done/fault), Fault (none/torque_limit/stall/timeout/
                            communication_loss), Enabled; Torque 0..6 Nm / 0.001;
                            Speed 0..400 rpm / 0.1; Angle 0..65535 deg / 1; SeqEcho 0..255
SD_Engage      0x220   4    ScrewKey 0..65535, Condition (normal/rusted) -- simulation only
SD_Heartbeat   0x710   2    AliveCounter 0..255, State
=============  ======  ===  =========================================================================

Where the numbers come from: the OnRobot Screwdriver (the tool 001 Sec. 5.3 mounts on its UR5)
is specified for 0.15-5 Nm output torque and 0-340 rpm output speed (OnRobot Screwdriver
datasheet); the torque limit and speed ranges are exactly those. The status torque reads up to
6 Nm so that a sensor reading just past the 5 Nm limit is still representable. 50 turns
(18000 deg) covers the longest screw the tool takes (M6, about 50 mm at 1 mm pitch).

Every encoder checks every value against the DBC range before packing and raises
:class:`OutOfRange` naming message, signal, value and range. :func:`decode` raises
:class:`UnknownFrameId`, :class:`WrongLength` or :class:`OutOfRange`; all three derive from
:class:`CodecError` (a ``ValueError``) so a driver can count and skip a bad frame.
"""

from __future__ import annotations

import functools
import importlib.resources
import math
import zlib
from dataclasses import dataclass, fields
from enum import IntEnum
from pathlib import Path
from typing import Any

import cantools

DBC_PATH = Path(str(importlib.resources.files("drivers.screwdriver") / "screwdriver.dbc"))  # package data
_DB = cantools.database.load_file(str(DBC_PATH))
_MESSAGES = {m.name: m for m in _DB.messages}

COMMAND_ID = 0x200
STATUS_ID = 0x210
ENGAGE_ID = 0x220
HEARTBEAT_ID = 0x710

# Physical limits of the tool (OnRobot Screwdriver datasheet), mirrored from the DBC.
TORQUE_MIN_NM = 0.15
TORQUE_MAX_NM = 5.0
SPEED_MAX_RPM = 340.0
RELEASE_ANGLE_MAX_DEG = 18000.0


class DeviceState(IntEnum):
    """SD_Status.State / SD_Heartbeat.State."""

    IDLE = 0
    RUNNING = 1
    DONE = 2
    FAULT = 3


class FaultCode(IntEnum):
    """SD_Status.Fault; the driver also uses these codes for faults it detects itself."""

    NONE = 0
    TORQUE_LIMIT = 1
    STALL = 2
    TIMEOUT = 3
    COMMUNICATION_LOSS = 4


class Direction(IntEnum):
    """SD_Command.Direction."""

    LOOSEN = 0
    TIGHTEN = 1


class Condition(IntEnum):
    """SD_Engage.Condition, the same words as ``planner.domain.Task.condition``."""

    NORMAL = 0
    RUSTED = 1


def as_condition(condition: str | int | Condition) -> Condition:
    """``"normal"``/``"rusted"`` (any case), 0/1 or a :class:`Condition` -> :class:`Condition`.

    Raises:
        ValueError: anything else, naming the accepted words.
    """
    if isinstance(condition, str):
        try:
            return Condition[condition.upper()]
        except KeyError:
            raise ValueError(f"condition {condition!r}: must be 'normal' or 'rusted'") from None
    try:
        return Condition(int(condition))
    except ValueError:
        raise ValueError(f"condition {condition!r}: must be 'normal' or 'rusted'") from None


class CodecError(ValueError):
    """A frame or value the codec refuses."""


class UnknownFrameId(CodecError):
    """The id is not in the DBC."""


class WrongLength(CodecError):
    """The payload length differs from the DBC's DLC."""


class OutOfRange(CodecError):
    """A value outside its signal's DBC range (or an enum value without a name)."""


@dataclass(frozen=True, slots=True)
class Command:
    """SD_Command, cobot to screwdriver."""

    seq: int
    enable: bool = True
    direction: Direction = Direction.LOOSEN
    start: bool = False
    stop: bool = False
    fault_reset: bool = False
    torque_limit_nm: float = TORQUE_MAX_NM
    speed_rpm: float = 200.0
    release_angle_deg: float = 0.0


@dataclass(frozen=True, slots=True)
class Status:
    """SD_Status, screwdriver to cobot."""

    state: DeviceState
    fault: FaultCode
    enabled: bool
    torque_nm: float
    speed_rpm: float
    angle_deg: float
    seq_echo: int


@dataclass(frozen=True, slots=True)
class Engage:
    """SD_Engage, simulation only: which screw the bit sits on."""

    screw_key: int
    condition: Condition


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """SD_Heartbeat, screwdriver to cobot."""

    alive: int
    state: DeviceState


Message = Command | Status | Engage | Heartbeat


def screw_key(screw_id: str) -> int:
    """The 16-bit key SD_Engage carries for a screw id: CRC-32 of its UTF-8 bytes, low 16 bits.

    Stable across processes and Python versions (unlike ``hash``), so the emulator draws the
    same screw whether it is told in-process or over CAN.
    """
    return zlib.crc32(screw_id.encode("utf-8")) & 0xFFFF


_LIMITS = {
    m.name: tuple((sig.name, sig.minimum, sig.maximum, f" {sig.unit}" if sig.unit else "") for sig in m.signals)
    for m in _DB.messages
}
_DIGITS = {  # decimals of each scaled signal, to undo binary float noise after decoding
    m.name: tuple((sig.name, max(0, -math.floor(math.log10(sig.scale)))) for sig in m.signals if sig.scale != 1)
    for m in _DB.messages
}


_INTLIKE = (bool, IntEnum)
_NUMBER = (int, float)  # a tuple: isinstance against a ``int | float`` union object is several times slower


def _check(name: str, values: dict[str, Any]) -> None:
    for sig, lo, hi, unit in _LIMITS[name]:
        v = values[sig]
        if not isinstance(v, _NUMBER) or (isinstance(v, float) and not math.isfinite(v)):
            raise OutOfRange(f"{name}.{sig}: {v!r} is not a finite number")
        if v < lo or v > hi:
            raise OutOfRange(f"{name}.{sig}: {v:g}{unit} is outside [{lo:g}, {hi:g}]{unit}")


def _encode(name: str, values: dict[str, Any]) -> tuple[int, bytes]:
    try:
        return _encode_cached(name, tuple(values.items()))
    except TypeError:  # an unhashable value: let the checks name it
        return _encode_uncached(name, values)


@functools.lru_cache(maxsize=4096)
def _encode_cached(name: str, items: tuple[tuple[str, Any], ...]) -> tuple[int, bytes]:
    # Pure function of its arguments; cyclic frames repeat (idle status, heartbeat), so caching
    # turns most encodes into a dict look-up.
    return _encode_uncached(name, dict(items))


def _encode_uncached(name: str, values: dict[str, Any]) -> tuple[int, bytes]:
    msg = _MESSAGES[name]
    _check(name, values)
    ints = {k: int(v) if isinstance(v, _INTLIKE) else v for k, v in values.items()}
    try:
        data = msg.encode(ints, strict=False)  # _check has done what strict=True would, with clearer words
    except cantools.database.EncodeError as exc:  # pragma: no cover - _check catches these first
        raise OutOfRange(f"{name}: {exc}") from exc
    return msg.frame_id, bytes(data)


def encode_command(
    *,
    seq: int,
    enable: bool = True,
    direction: Direction = Direction.LOOSEN,
    start: bool = False,
    stop: bool = False,
    fault_reset: bool = False,
    torque_limit_nm: float = TORQUE_MAX_NM,
    speed_rpm: float = 200.0,
    release_angle_deg: float = 0.0,
) -> tuple[int, bytes]:
    """Pack an SD_Command.

    Returns:
        ``(COMMAND_ID, 8 bytes)``.

    Raises:
        OutOfRange: a value outside its DBC range, e.g. a torque limit above 5 Nm.
    """
    return _encode(
        "SD_Command",
        {
            "Enable": enable,
            "Direction": direction,
            "Start": start,
            "Stop": stop,
            "FaultReset": fault_reset,
            "TorqueLimit": torque_limit_nm,
            "Speed": speed_rpm,
            "ReleaseAngle": release_angle_deg,
            "SeqCounter": seq,
        },
    )


def encode_status(
    *,
    state: DeviceState,
    fault: FaultCode,
    enabled: bool,
    torque_nm: float,
    speed_rpm: float,
    angle_deg: float,
    seq_echo: int,
) -> tuple[int, bytes]:
    """Pack an SD_Status (the emulator's side). Raises :class:`OutOfRange`."""
    return _encode(
        "SD_Status",
        {
            "State": state,
            "Fault": fault,
            "Enabled": enabled,
            "Torque": torque_nm,
            "Speed": speed_rpm,
            "Angle": angle_deg,
            "SeqEcho": seq_echo,
        },
    )


def encode_engage(*, screw_key: int, condition: Condition) -> tuple[int, bytes]:
    """Pack an SD_Engage. Raises :class:`OutOfRange`."""
    return _encode("SD_Engage", {"ScrewKey": screw_key, "Condition": condition})


def encode_heartbeat(*, alive: int, state: DeviceState) -> tuple[int, bytes]:
    """Pack an SD_Heartbeat. Raises :class:`OutOfRange`."""
    return _encode("SD_Heartbeat", {"AliveCounter": alive, "State": state})


def encode(message: Message) -> tuple[int, bytes]:
    """Pack any typed message (its fields are the encoder's keyword arguments, name for name)."""
    encoder = {Command: encode_command, Status: encode_status, Engage: encode_engage,
               Heartbeat: encode_heartbeat}[type(message)]
    return encoder(**{f.name: getattr(message, f.name) for f in fields(message)})
    raise TypeError(f"not a screwdriver message: {message!r}")


def _enum(cls: type[IntEnum], name: str, value: Any) -> Any:
    try:
        return cls(int(value))
    except ValueError:
        raise OutOfRange(f"{name}: {value} is not a valid {cls.__name__}") from None


def decode(frame_id: int, data: bytes | bytearray) -> Message:
    """Unpack one frame into its typed message.

    Raises:
        UnknownFrameId: the id is not one of the four messages.
        WrongLength: ``len(data)`` differs from the DBC length.
        OutOfRange: a raw value decodes outside its DBC range or names no enum member.
    """
    return _decode_cached(frame_id, bytes(data))


@functools.lru_cache(maxsize=4096)
def _decode_cached(frame_id: int, data: bytes) -> Message:
    # Pure, and the messages are frozen: a repeated frame (idle status, heartbeat) is a look-up.
    return _decode_uncached(frame_id, data)


def _decode_uncached(frame_id: int, data: bytes) -> Message:
    try:
        msg = _DB.get_message_by_frame_id(frame_id)
    except KeyError:
        raise UnknownFrameId(f"unknown frame id 0x{frame_id:03X}") from None
    if len(data) != msg.length:
        raise WrongLength(f"{msg.name} (0x{frame_id:03X}): {len(data)} bytes, expected {msg.length}")
    v = msg.decode(bytes(data), decode_choices=False, scaling=True)
    _check(msg.name, v)
    for sig, digits in _DIGITS[msg.name]:  # 0.1 * 3 -> 0.3, not 0.30000000000000004
        v[sig] = round(v[sig], digits)
    n = msg.name
    if frame_id == COMMAND_ID:
        return Command(
            seq=int(v["SeqCounter"]),
            enable=bool(v["Enable"]),
            direction=_enum(Direction, f"{n}.Direction", v["Direction"]),
            start=bool(v["Start"]),
            stop=bool(v["Stop"]),
            fault_reset=bool(v["FaultReset"]),
            torque_limit_nm=float(v["TorqueLimit"]),
            speed_rpm=float(v["Speed"]),
            release_angle_deg=float(v["ReleaseAngle"]),
        )
    if frame_id == STATUS_ID:
        return Status(
            state=_enum(DeviceState, f"{n}.State", v["State"]),
            fault=_enum(FaultCode, f"{n}.Fault", v["Fault"]),
            enabled=bool(v["Enabled"]),
            torque_nm=float(v["Torque"]),
            speed_rpm=float(v["Speed"]),
            angle_deg=float(v["Angle"]),
            seq_echo=int(v["SeqEcho"]),
        )
    if frame_id == ENGAGE_ID:
        return Engage(screw_key=int(v["ScrewKey"]), condition=_enum(Condition, f"{n}.Condition", v["Condition"]))
    return Heartbeat(alive=int(v["AliveCounter"]), state=_enum(DeviceState, f"{n}.State", v["State"]))


def message_name(frame_id: int) -> str:
    """DBC name of a frame id, or ``""`` for an id the DBC does not know."""
    try:
        return _DB.get_message_by_frame_id(frame_id).name
    except KeyError:
        return ""


def signals(frame_id: int, data: bytes | bytearray) -> dict[str, float | int]:
    """The frame's signals as plain numbers (for JSON logs); ``{}`` for a frame the codec refuses."""
    try:
        return dict(_signals_cached(frame_id, bytes(data)))
    except CodecError:
        return {}


@functools.lru_cache(maxsize=4096)
def _signals_cached(frame_id: int, data: bytes) -> tuple[tuple[str, float | int], ...]:
    _decode_cached(frame_id, data)  # refuse what decode refuses
    msg = _DB.get_message_by_frame_id(frame_id)
    values = msg.decode(data, decode_choices=False, scaling=True)
    for sig, digits in _DIGITS[msg.name]:
        values[sig] = round(values[sig], digits)
    return tuple(values.items())


def signal_resolution(message: str, signal: str) -> float:
    """The DBC scale of one signal (what a round trip may lose, at most half of it)."""
    return float(_DB.get_message_by_name(message).get_signal_by_name(signal).scale)
