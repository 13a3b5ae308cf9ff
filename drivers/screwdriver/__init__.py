"""The CAN screwdriver: DBC file, frame codec, driver and the emulator that stands in for the tool.

Modules: ``codec`` (pure frame codec over ``screwdriver.dbc``), ``bus`` (``open_bus``,
``frame_logger``, ``FrameRecord``), ``driver`` (``ScrewdriverDriver``), ``loosening`` (screw
model), ``emulator`` (``ScrewdriverEmulator``; also ``python -m drivers.screwdriver.emulator``).
Names are imported lazily so that running the emulator module as a script stays clean.
"""

from importlib import import_module
from typing import Any

_EXPORTS = {
    "BUS_KINDS": "bus",
    "BusConfigError": "bus",
    "FrameRecord": "bus",
    "frame_logger": "bus",
    "open_bus": "bus",
    "DBC_PATH": "codec",
    "CodecError": "codec",
    "Condition": "codec",
    "DeviceState": "codec",
    "FaultCode": "codec",
    "DriverStats": "driver",
    "JobOutcome": "driver",
    "ScrewdriverDriver": "driver",
    "UnscrewHandle": "driver",
    "FaultInjection": "emulator",
    "ScrewdriverEmulator": "emulator",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(f"drivers.screwdriver.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'drivers.screwdriver' has no attribute {name!r}")
