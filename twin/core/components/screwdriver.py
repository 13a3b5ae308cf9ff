"""The ``screwdriver`` component: the virtual CAN link between the driver and the emulated device.

Lock-step exchanges frames at every macro step. Otherwise the link is exchanged when a frame is due:
every step while a job runs or the driver sent something, else at the device's next cyclic idle status
or heartbeat (``ScrewdriverEmulator.next_due_tick``); an emulator in another process is always polled.
"""

from __future__ import annotations

import math

from twin.core import events as ev
from twin.core.components.clock import NEVER, clock
from twin.core.context import run_state
from twin.errors import TwinError


class EmulatorUnavailable(TwinError):
    """``--external-emulator``: no emulator answers on the bus (the message names the bus and the fix)."""


@run_state("exchanges", "tx_seen", "frames")
class ScrewdriverLink:
    def __init__(self, cfg, seed: int):
        from drivers.screwdriver.bus import open_bus
        from drivers.screwdriver.driver import ScrewdriverDriver

        if cfg.external_emulator and cfg.bus == "virtual":
            raise EmulatorUnavailable("--external-emulator: the virtual bus lives inside this process, so no other "
                                      "process can reach it; use --bus udp_multicast or --bus socketcan")
        self.cfg = cfg
        self.lockstep = cfg.lockstep
        self.exchanges = 0  # driver/device exchanges (twin bench's work counts)
        self.frames: list[ev.CanFrame] = []  # the frames of the last step's exchanges, as log records
        channel = cfg.channel()
        self.bus = open_bus(cfg.bus, channel)
        self.emulator = None
        self.emu_bus = None
        try:
            from drivers.screwdriver.emulator import TICK_S

            self.tick_s = TICK_S  # the device's mechanics tick: frames fall due on it
            if not cfg.external_emulator:
                from drivers.screwdriver.emulator import ScrewdriverEmulator

                self.emu_bus = open_bus(cfg.bus, channel)
                # Idle status every 100 ms (10 ms while loosening): the same information, a tenth of the frames.
                self.emulator = ScrewdriverEmulator(self.emu_bus, seed=seed, idle_status_period_s=0.1)
            self.driver = ScrewdriverDriver(self.bus)
            self.tx_seen = self.driver.tx_count if hasattr(self.driver, "tx_count") else -1
            if cfg.external_emulator:
                self._await_emulator()
        except BaseException:
            self.close()
            raise

    def _await_emulator(self) -> None:
        """An external emulator must be alive before the first step: wait for its heartbeat, or refuse."""
        cfg = self.cfg
        if self.driver.wait_for_heartbeat(cfg.emulator_timeout_s) is None:
            raise EmulatorUnavailable(
                f"--external-emulator: no heartbeat from the screwdriver emulator on {cfg.bus} "
                f"{cfg.bus_channel} within {cfg.emulator_timeout_s:g} s (--emulator-timeout); start it "
                f"with `python -m drivers.screwdriver.emulator --bus {cfg.bus} --channel {cfg.bus_channel}`")

    def quiet(self) -> bool:
        """Between jobs (a running job's command repeats and supervision are on the 10 ms grid), with the
        device in this process: its frames are exchanged when due, in a skipped stretch too."""
        return self.emulator is not None and not self.driver.busy

    def next_step(self, n: int) -> int:
        """Every step while a job runs; otherwise none: the frames due in a skipped stretch are exchanged
        at the step ends lock-step would use (:meth:`exchange_between`)."""
        return NEVER if self.quiet() else n

    def action(self, task, rng):
        """The tool action that unscrews ``task`` through this link."""
        from twin.core.tool_actions import ScrewdriverAction

        return ScrewdriverAction(self.driver, self.emulator, task, rng)

    def due(self, t: float) -> bool:
        """Whether the link must be exchanged at ``t`` (module docstring)."""
        if self.lockstep or self.emulator is None:
            return True
        return self.driver.exchange_due(self.tx_seen) or self.emulator.next_due_tick() <= int(t / self.tick_s + 1e-6)

    def step(self, t: float, decode: bool) -> int:
        """The step ending at ``t``: the exchange when one is due (``frames``: its frames, decoded for the log
        when ``decode``); the number of frames exchanged."""
        if not self.due(t):
            self.frames = []
            return 0
        count, self.frames = self.exchange(t, decode)
        return count

    def skip(self, n: int, n_end: int, h: float, decode: bool) -> int:
        """Steps ``n .. n_end - 1`` skipped: the exchanges due meanwhile (:meth:`exchange_between`)."""
        count, self.frames = self.exchange_between(n, n_end, h, decode)
        return count

    def exchange(self, t: float, decode: bool) -> tuple[int, list[ev.CanFrame]]:
        """Device and driver at ``t``: (frames exchanged, the frames as log records when ``decode``)."""
        self.exchanges += 1
        if self.emulator is not None:
            self.emulator.step(t)
        self.driver.step(t)
        self.tx_seen = getattr(self.driver, "tx_count", -1)
        frames = self.driver.drain_log()
        if not decode:
            return len(frames), []
        return len(frames), [ev.CanFrame(f.t, f.arbitration_id, f.data, f.direction, f.name, f.signals)
                             for f in frames]

    def exchange_between(self, n: int, n_end: int, h: float, decode: bool) -> tuple[int, list[ev.CanFrame]]:
        """The exchanges at the ends of steps ``n .. n_end - 1`` where the device has a frame due (its idle
        status and heartbeat), as lock-step would at every step end."""
        em, tick = self.emulator, self.tick_s
        count = 0
        frames: list[ev.CanFrame] = []
        for _ in range(10000):
            d = em.next_due_tick()
            m = max(n + 1, int(math.ceil(d * tick / h - 1e-6)))
            while int(clock(m, h) / tick + 1e-6) < d:
                m += 1
            if m > n_end:
                break
            c, f = self.exchange(clock(m, h), decode)
            count += c
            frames += f
        return count, frames

    def open_log(self, path):
        return self.driver.open_log(path) if hasattr(self.driver, "open_log") else None

    @property
    def stats(self) -> dict:
        return dict(getattr(getattr(self, "driver", None), "stats", {}) or {})

    def close(self) -> None:
        for bus in (getattr(self, "bus", None), getattr(self, "emu_bus", None)):
            if bus is not None:
                try:
                    bus.shutdown()
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass
        self.bus = self.emu_bus = None
