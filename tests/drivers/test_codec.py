"""Codec properties: round trips within the DBC scaling, refusal of out-of-range values and bad frames."""

from __future__ import annotations

import math

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.screwdriver import codec
from drivers.screwdriver.codec import (
    Command,
    Condition,
    DeviceState,
    Direction,
    Engage,
    FaultCode,
    Heartbeat,
    OutOfRange,
    Status,
    UnknownFrameId,
    WrongLength,
)

counters = st.integers(0, 255)


def floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(
    seq=counters,
    flags=st.tuples(*[st.booleans()] * 5),
    direction=st.sampled_from(Direction),
    torque=floats(0.15, 5.0),
    speed=floats(0.0, 340.0),
    angle=floats(0.0, 18000.0),
)
def test_command_round_trip(seq, flags, direction, torque, speed, angle):
    enable, start, stop, reset, _ = flags
    frame_id, data = codec.encode_command(
        seq=seq,
        enable=enable,
        direction=direction,
        start=start,
        stop=stop,
        fault_reset=reset,
        torque_limit_nm=torque,
        speed_rpm=speed,
        release_angle_deg=angle,
    )
    assert frame_id == codec.COMMAND_ID and len(data) == 8
    m = codec.decode(frame_id, data)
    assert isinstance(m, Command)
    assert (m.seq, m.enable, m.direction, m.start, m.stop, m.fault_reset) == (
        seq,
        enable,
        direction,
        start,
        stop,
        reset,
    )
    assert abs(m.torque_limit_nm - torque) <= 0.0005 + 1e-9
    assert abs(m.speed_rpm - speed) <= 0.05 + 1e-9
    assert abs(m.release_angle_deg - angle) <= 0.5 + 1e-9
    # Re-encoding the decoded message is exact: the codec is a bijection on the raw grid.
    assert codec.encode(m) == (frame_id, data)


@settings(max_examples=300, deadline=None)
@given(
    state=st.sampled_from(DeviceState),
    fault=st.sampled_from(FaultCode),
    enabled=st.booleans(),
    torque=floats(0.0, 6.0),
    speed=floats(0.0, 400.0),
    angle=floats(0.0, 65535.0),
    seq=counters,
)
def test_status_round_trip(state, fault, enabled, torque, speed, angle, seq):
    frame_id, data = codec.encode_status(
        state=state, fault=fault, enabled=enabled, torque_nm=torque, speed_rpm=speed, angle_deg=angle, seq_echo=seq
    )
    m = codec.decode(frame_id, data)
    assert isinstance(m, Status)
    assert (m.state, m.fault, m.enabled, m.seq_echo) == (state, fault, enabled, seq)
    assert abs(m.torque_nm - torque) <= 0.0005 + 1e-9
    assert abs(m.speed_rpm - speed) <= 0.05 + 1e-9
    assert abs(m.angle_deg - angle) <= 0.5 + 1e-9


@given(alive=counters, state=st.sampled_from(DeviceState), key=st.integers(0, 0xFFFF), cond=st.sampled_from(Condition))
def test_heartbeat_and_engage_round_trip(alive, state, key, cond):
    assert codec.decode(*codec.encode_heartbeat(alive=alive, state=state)) == Heartbeat(alive, state)
    assert codec.decode(*codec.encode_engage(screw_key=key, condition=cond)) == Engage(key, cond)


_RANGES = {
    "torque_limit_nm": (0.15, 5.0),
    "speed_rpm": (0.0, 340.0),
    "release_angle_deg": (0.0, 18000.0),
    "seq": (0, 255),
}
_SIGNAL = {
    "torque_limit_nm": "TorqueLimit",
    "speed_rpm": "Speed",
    "release_angle_deg": "ReleaseAngle",
    "seq": "SeqCounter",
}


@settings(max_examples=200, deadline=None)
@given(
    field=st.sampled_from(sorted(_RANGES)),
    above=st.booleans(),
    excess=st.floats(1e-3, 1e6, allow_nan=False),
)
def test_command_out_of_range_refused(field, above, excess):
    lo, hi = _RANGES[field]
    bad = hi + excess if above else lo - excess
    if field == "seq":
        bad = int(math.ceil(bad)) if above else int(math.floor(bad))
    kwargs = {"seq": 1, field: bad}
    with pytest.raises(OutOfRange, match=rf"SD_Command\.{_SIGNAL[field]}: .* is outside \["):
        codec.encode_command(**kwargs)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_refused(value):
    with pytest.raises(OutOfRange, match="SD_Command.TorqueLimit: .* not a finite number"):
        codec.encode_command(seq=0, torque_limit_nm=value)


def test_torque_above_tool_maximum_names_the_limit():
    with pytest.raises(OutOfRange) as err:
        codec.encode_command(seq=0, torque_limit_nm=5.5)
    assert str(err.value) == "SD_Command.TorqueLimit: 5.5 Nm is outside [0.15, 5] Nm"


@given(data=st.binary(min_size=0, max_size=8), frame_id=st.integers(0, 0x7FF))
def test_decode_refuses_or_returns_typed(data, frame_id):
    """Any frame either decodes to a typed message or raises one of the codec's errors."""
    try:
        m = codec.decode(frame_id, data)
    except UnknownFrameId:
        assert frame_id not in (codec.COMMAND_ID, codec.STATUS_ID, codec.ENGAGE_ID, codec.HEARTBEAT_ID)
    except WrongLength:
        assert (
            len(data) != {codec.COMMAND_ID: 8, codec.STATUS_ID: 8, codec.ENGAGE_ID: 4, codec.HEARTBEAT_ID: 2}[frame_id]
        )
    except OutOfRange:
        pass
    else:
        assert isinstance(m, Command | Status | Engage | Heartbeat)


def test_decode_errors_are_specific():
    with pytest.raises(UnknownFrameId, match="0x123"):
        codec.decode(0x123, bytes(8))
    with pytest.raises(WrongLength, match=r"SD_Status \(0x210\): 7 bytes, expected 8"):
        codec.decode(codec.STATUS_ID, bytes(7))
    with pytest.raises(OutOfRange, match=r"SD_Status.Fault: 7 is outside \[0, 4\]"):
        codec.decode(codec.STATUS_ID, bytes([0b111000, 0, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(OutOfRange, match="SD_Command.TorqueLimit"):
        codec.decode(codec.COMMAND_ID, bytes(8))  # torque limit 0 Nm is below 0.15 Nm


def test_dbc_states_its_ranges():
    db = cantools.database.load_file(str(codec.DBC_PATH))
    cmd = db.get_message_by_name("SD_Command")
    torque = cmd.get_signal_by_name("TorqueLimit")
    assert (torque.minimum, torque.maximum, torque.unit) == (0.15, 5, "Nm")
    assert "0.15 to 5 Nm" in torque.comment
    assert cmd.get_signal_by_name("Speed").maximum == 340
    assert db.get_message_by_name("SD_Status").cycle_time == 10
    assert db.get_message_by_name("SD_Heartbeat").cycle_time == 100
    for msg in db.messages:
        assert msg.comment, msg.name
        for sig in msg.signals:
            assert sig.comment, f"{msg.name}.{sig.name}"


def test_screw_key_is_stable():
    # CRC-32("s1") = 0x141538F0 (the standard zlib polynomial): the key is its low 16 bits.
    assert codec.screw_key("s1") == 0x38F0
    assert codec.screw_key("s1") == codec.screw_key("s1") and codec.screw_key("s1") != codec.screw_key("s2")
    assert 0 <= codec.screw_key("a long screw name") <= 0xFFFF
