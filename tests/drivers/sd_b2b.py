"""Back-to-back suite: the blocking driver against an emulator on a real bus, in wall-clock time.

Run in-process (``run_suite("virtual", ...)``: the emulator runs its real-time loop in a thread)
or as a script inside a network namespace, where every scenario starts the emulator as its own
process (``python -m drivers.screwdriver.emulator``) exactly as a docker service would::

    python tests/drivers/sd_b2b.py --bus udp_multicast --channel 239.74.163.2 --out DIR

It prints one JSON object: per scenario the outcome fields, plus ping round trips and log paths.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from drivers.screwdriver import codec
from drivers.screwdriver.bus import frame_logger, open_bus
from drivers.screwdriver.driver import JobOutcome, ScrewdriverDriver
from drivers.screwdriver.emulator import FaultInjection, ScrewdriverEmulator
from drivers.screwdriver.loosening import draw_screw

SEED = 5
# Scenario name -> emulator options (fault switches timed from the emulator's start).
SCENARIOS: dict[str, dict[str, Any]] = {
    "normal": {},
    "rusted": {},
    "bus_off": {"bus_off_after": 0.6},
    "stuck": {"stuck_after": 0.6},
}
REPO = Path(__file__).resolve().parents[2]


def rusted_screw_id(seed: int = SEED) -> str:
    """A screw id whose rusted breakaway is well above the tool's 5 Nm (the draw is deterministic)."""
    return next(
        sid
        for i in range(100)
        if draw_screw(seed, codec.screw_key(sid := f"rusted-{i}"), codec.Condition.RUSTED).breakaway_nm > 6.0
    )


def _outcome(o: JobOutcome) -> dict[str, Any]:
    return {
        "status": o.status,
        "fault": o.fault.name,
        "detail": o.detail,
        "peak_torque_nm": o.peak_torque_nm,
        "turns": o.turns,
        "duration_s": o.duration_s,
        "retries": o.retries,
    }


class _ThreadEmulator:
    def __init__(self, kind: str, channel: str, opts: dict[str, Any], log: Path) -> None:
        self.bus = open_bus(kind, channel)
        self.log = frame_logger(log)
        self.emu = ScrewdriverEmulator(
            self.bus, seed=SEED, faults=FaultInjection(), listeners=[self.log], record_frames=False
        )
        self.stop = threading.Event()
        self.timers = [
            threading.Timer(opts[k], setattr, (self.emu.faults, k.removesuffix("_after"), True)) for k in opts
        ]
        self.thread = threading.Thread(target=self.emu.run, kwargs={"stop": self.stop}, daemon=True)
        self.thread.start()
        for t in self.timers:
            t.start()

    def close(self) -> int:
        for t in self.timers:
            t.cancel()
        self.stop.set()
        self.thread.join(5)
        self.log.stop()
        self.bus.shutdown()
        return 0


class _ProcessEmulator:
    def __init__(self, kind: str, channel: str, opts: dict[str, Any], log: Path) -> None:
        cmd = [
            sys.executable,
            "-m",
            "drivers.screwdriver.emulator",
            "--bus",
            kind,
            "--channel",
            channel,
            "--seed",
            str(SEED),
            "--log",
            str(log),
            "--duration",
            "60",
        ]
        for k, v in opts.items():
            cmd += ["--" + k.replace("_", "-"), str(v)]
        self.proc = subprocess.Popen(cmd, cwd=REPO, stderr=subprocess.PIPE, text=True)
        line = self.proc.stderr.readline()  # "emulator ready ..." once it listens
        if "ready" not in line:
            raise RuntimeError(f"emulator did not start: {line}{self.proc.stderr.read()}")

    def close(self) -> int:
        self.proc.send_signal(signal.SIGTERM)
        try:
            rc = self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.proc.stderr.close()
        return rc


def run_suite(kind: str, channel: str, out: Path, emulator: str = "thread") -> dict[str, Any]:
    """Run every scenario; returns the JSON-able results."""
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"bus": kind, "emulator": emulator}
    for name, opts in SCENARIOS.items():
        emu_log, drv_log = out / f"{name}-emulator.log", out / f"{name}-driver.log"
        dev = (_ThreadEmulator if emulator == "thread" else _ProcessEmulator)(kind, channel, opts, emu_log)
        bus = open_bus(kind, channel)
        logger = frame_logger(drv_log)
        drv = ScrewdriverDriver(bus, listeners=[logger])
        try:
            t_ready = time.monotonic()
            while drv.ping(timeout_s=0.05) is None:  # the multicast join can take a moment
                if time.monotonic() - t_ready > 5.0:
                    raise RuntimeError(f"{name}: emulator does not answer on {kind}:{channel}")
            rtts = [drv.ping(timeout_s=0.5) for _ in range(20)] if name == "normal" else []
            screw = rusted_screw_id() if name == "rusted" else "s1"
            drv.send_engage(screw, "rusted" if name == "rusted" else "normal", time.monotonic())
            wall0 = time.monotonic()
            o = drv.unscrew(screw, turns=6.0 if name in ("bus_off", "stuck") else 1.0)
            r = _outcome(o) | {"wall_s": time.monotonic() - wall0, "stats": vars_of(drv.stats)}
            if rtts:
                ok = [x for x in rtts if x is not None]
                r["ping_answered"] = len(ok)
                r["ping_median_us"] = statistics.median(ok) * 1e6 if ok else None
        finally:
            logger.stop()
            bus.shutdown()
            r_rc = dev.close()
        r["emulator_rc"] = r_rc
        r["logs"] = [str(emu_log), str(drv_log)]
        results[name] = r
    return results


def vars_of(obj: Any) -> dict[str, Any]:
    return {k: getattr(obj, k) for k in obj.__slots__}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bus", required=True)
    ap.add_argument("--channel", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--emulator", choices=("thread", "process"), default="process")
    a = ap.parse_args()
    os.chdir(REPO)
    print(json.dumps(run_suite(a.bus, a.channel, a.out, a.emulator)))


if __name__ == "__main__":
    main()
