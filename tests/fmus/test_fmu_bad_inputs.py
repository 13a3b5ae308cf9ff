"""Bad inputs give fmi2Error and a log message; the instance (and the process) carry on."""

from __future__ import annotations

import ctypes
import math
from typing import Any

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error, fmi2Real, fmi2ValueReference


def _raw_set_real(raw: Any, name: str, value: float) -> int:
    """Call fmi2SetReal through the bare ctypes function to see the status code itself."""
    f = raw.slave._functions["fmi2SetReal"]
    vr = (fmi2ValueReference * 1)(raw.vr[name])
    val = (fmi2Real * 1)(value)
    return f(raw.slave.component, vr, 1, val)


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("target_x", math.nan, "target_x = nan is not a finite number"),
        ("target_y", math.inf, "target_y = inf is not a finite number"),
        ("work_time", -1.0, "work_time = -1 is outside its range"),
        ("robot_z", 50.0, "robot_z = 50 is outside its range"),
        ("hint_x", 1.5, "hint_x = 1.5 is outside its range"),
    ],
)
def test_bad_real_input_is_error_with_message(raw: Any, name: str, value: float, message: str) -> None:
    raw.slave.doStep(0.0, 0.1)
    before = raw.get(name)
    assert _raw_set_real(raw, name, value) == fmi2Error
    assert raw.messages and raw.messages[-1][0] == fmi2Error
    assert message in raw.messages[-1][1]
    # Nothing was stored, and the instance keeps stepping.
    assert raw.get(name) == before
    raw.slave.doStep(0.1, 0.1)
    assert all(math.isfinite(v) for v in raw.get("hand_x", "hand_y", "hand_z"))


def test_fmpy_raises_on_nan_target(raw: Any) -> None:
    with pytest.raises(FMICallException, match="fmi2SetReal failed with status 3"):
        raw.set(target_x=math.nan)
    with pytest.raises(FMICallException, match="fmi2SetReal failed with status 3"):
        raw.set(work_time=-0.5)
    assert any("work_time" in m for _, m in raw.messages)


def test_bad_integer_inputs(raw: Any) -> None:
    for values in ({"command": 4}, {"command": -1}, {"condition": 2}):
        with pytest.raises(FMICallException):
            raw.set(**values)
        assert "outside its range" in raw.messages[-1][1]


def test_rejected_call_changes_nothing(raw: Any) -> None:
    """A call with one bad value among good ones stores none of them."""
    f = raw.slave._functions["fmi2SetReal"]
    vr = (fmi2ValueReference * 2)(raw.vr["target_x"], raw.vr["target_y"])
    val = (fmi2Real * 2)(0.2, math.nan)
    assert f(raw.slave.component, vr, 2, val) == fmi2Error
    assert raw.get("target_x", "target_y") == [0.75, 0.0]


def test_misuse_is_error_not_crash(raw: Any) -> None:
    c = raw.slave.component
    fn = raw.slave._functions
    # Outputs and fixed parameters cannot be set during stepping.
    assert _raw_set_real(raw, "hand_x", 0.1) == fmi2Error
    assert "output" in raw.messages[-1][1]
    assert _raw_set_real(raw, "hand_speed", 0.2) == fmi2Error
    assert "fixed after initialisation" in raw.messages[-1][1]
    # Unknown value reference, NaN or negative step, a step that skips time.
    vr = (fmi2ValueReference * 1)(9999)
    assert fn["fmi2GetReal"](c, vr, 1, (fmi2Real * 1)()) == fmi2Error
    assert fn["fmi2DoStep"](c, 0.0, math.nan, 1) == fmi2Error
    assert fn["fmi2DoStep"](c, 0.0, -0.1, 1) == fmi2Error
    assert fn["fmi2DoStep"](c, 7.0, 0.1, 1) == fmi2Error
    # Unsupported optional functions say so.
    assert fn["fmi2CancelStep"](c) == fmi2Error
    assert "not supported" in raw.messages[-1][1]
    order = (ctypes.c_int * 1)(1)
    assert fn["fmi2SetRealInputDerivatives"](c, vr, 1, order, (fmi2Real * 1)(0.0)) == fmi2Error
    assert fn["fmi2GetRealOutputDerivatives"](c, vr, 1, order, (fmi2Real * 1)()) == fmi2Error
    # Still alive and consistent.
    raw.slave.doStep(0.0, 0.5)
    assert raw.get("state") == [0]


def test_bad_parameters_fail_initialisation(make_raw: Any) -> None:
    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
        make_raw(parameters={"ws_x_min": 1.0, "ws_x_max": 0.0})
    with pytest.raises(FMICallException, match="fmi2SetReal"):
        make_raw(parameters={"hand_speed": 0.0})


def test_debug_logging_categories(raw: Any) -> None:
    raw.slave.setDebugLogging(True, ["logEvents"])
    raw.set(target_x=0.7, target_y=0.0, target_z=0.1, command=1, work_time=0.0)
    raw.slave.doStep(0.0, 5.0)
    events = [m for s, m in raw.messages if s == 0]
    assert events and "tasks_done 1" in events[-1]
    with pytest.raises(FMICallException, match="fmi2SetDebugLogging"):
        raw.slave.setDebugLogging(True, ["logEverything"])
    assert 'unknown log category "logEverything"' in raw.messages[-1][1]
