"""Test harness: a driver and an emulator on a private virtual channel, stepped like the twin steps them."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import can

from drivers.screwdriver.bus import open_bus
from drivers.screwdriver.driver import JobOutcome, ScrewdriverDriver, UnscrewHandle
from drivers.screwdriver.emulator import FaultInjection, ScrewdriverEmulator

H = 0.01  # the twin's macro step
_channels = itertools.count()


@dataclass
class Cell:
    """A driver and an emulator on one private virtual channel, stepped like the twin steps them."""

    driver: ScrewdriverDriver
    emulator: ScrewdriverEmulator
    buses: tuple[can.BusABC, can.BusABC]
    n: int = 0

    @property
    def t(self) -> float:
        return self.n * H

    def step(self) -> None:
        self.n += 1
        t = self.n * H  # integer step counter, never accumulated floats
        self.driver.step(t)
        self.emulator.step(t)

    def run(self, job: UnscrewHandle, t_max: float = 20.0, on_step: Callable[[Cell], None] | None = None) -> JobOutcome:
        while job.outcome is None and self.t < t_max:
            self.step()
            if on_step is not None:
                on_step(self)
        assert job.outcome is not None, f"no outcome within {t_max} s"
        return job.outcome

    def unscrew(self, screw_id: str = "s1", condition: str = "normal", **kw) -> JobOutcome:
        self.emulator.engage(screw_id, condition)
        on_step = kw.pop("on_step", None)
        t_max = kw.pop("t_max", 20.0)
        return self.run(self.driver.begin_unscrew(screw_id, t=self.t, **kw), t_max=t_max, on_step=on_step)

    def close(self) -> None:
        for bus in self.buses:
            bus.shutdown()


def make_cell(
    seed: int = 0, faults: FaultInjection | None = None, emulator_kw: dict | None = None, **driver_kw
) -> Cell:
    channel = f"sd-test-{next(_channels)}"
    a, b = open_bus("virtual", channel), open_bus("virtual", channel)
    emu = ScrewdriverEmulator(b, seed=seed, faults=faults, **(emulator_kw or {}))
    return Cell(driver=ScrewdriverDriver(a, **driver_kw), emulator=emu, buses=(a, b))
