"""Shared fixtures for the human-motion FMU tests: the built FMU and raw FMU2Slave instances."""

from __future__ import annotations

import ctypes
import shutil
from collections.abc import Iterator
from pathlib import Path

import fmpy
import pytest
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import read_model_description

from twin.core.components.human import fmu_path


@pytest.fixture(scope="session")
def fmu() -> Path:
    """The built FMU (tests/conftest.py builds it before collection)."""
    return fmu_path()


class RawSlave:
    """A plain fmpy FMU2Slave around the FMU, with its log messages captured."""

    def __init__(self, path: Path, name: str = "raw", parameters: dict | None = None) -> None:
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.unzipdir = fmpy.extract(str(path))
        self.messages: list[tuple[int, str]] = []

        def logger(env, inst, status, category, message):  # noqa: ANN001 - ctypes callback
            self.messages.append((status, message.decode()))

        self._logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self.callbacks))
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate(callbacks=self.callbacks)
        try:
            self.slave.setupExperiment(startTime=0.0)
            if parameters:
                self.set(**parameters)
            self.slave.enterInitializationMode()
            self.slave.exitInitializationMode()
        except Exception:
            self.slave.freeInstance()
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            raise

    def set(self, **values: float) -> None:
        reals = {k: v for k, v in values.items() if self.types[k] == "Real"}
        ints = {k: v for k, v in values.items() if self.types[k] == "Integer"}
        if reals:
            self.slave.setReal([self.vr[k] for k in reals], list(reals.values()))
        if ints:
            self.slave.setInteger([self.vr[k] for k in ints], [int(v) for v in ints.values()])

    def get(self, *names: str) -> list:
        out = []
        for n in names:
            if self.types[n] == "Real":
                out.append(self.slave.getReal([self.vr[n]])[0])
            else:
                out.append(self.slave.getInteger([self.vr[n]])[0])
        return out

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


@pytest.fixture
def raw(fmu: Path) -> Iterator[RawSlave]:
    s = RawSlave(fmu)
    yield s
    s.close()


@pytest.fixture
def make_raw(fmu: Path) -> Iterator[type[RawSlave]]:
    """Factory for extra RawSlave instances (closed at teardown)."""
    made: list[RawSlave] = []

    def factory(path: Path = fmu, name: str = "raw", parameters: dict | None = None) -> RawSlave:
        s = RawSlave(path, name, parameters)
        made.append(s)
        return s

    yield factory
    for s in made:
        s.close()
