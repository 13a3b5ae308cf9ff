"""CAN screwdriver round trips: request/response in microseconds, against raw python-can baselines.

    python -m benchmarks.bench_can [--repeat N] [--json]

Figures (each measured in this run, medians):

- ``raw_virtual_us``: baseline, a bare python-can frame there and back on two virtual buses in
  one thread (no codec, no device).
- ``virtual_stepped_us``: the twin's path, one thread: encode SD_Command, send, emulator step
  (decode, answer with SD_Status), receive, decode. Ratio against ``raw_virtual_us``.
- ``virtual_thread_us``: ``ScrewdriverDriver.ping`` against the emulator's real-time loop in a
  second thread (the GIL hand-over dominates).
- ``step_cost_us``: driver + emulator work per 10 ms macro step during an unscrew (what CAN
  adds to each twin step); ``stepped_rtf`` is simulated seconds per wall second of that loop;
  ``idle_step_cost_us`` the same with no job running (cyclic status and heartbeat only).
- ``udp_raw_us`` / ``udp_ping_us``: across two processes over udp_multicast inside a private
  network namespace (``unshare -n``): a bare echo process as baseline, then the driver's ping
  against ``python -m drivers.screwdriver.emulator``. ``null`` with a reason where no
  namespace can be made.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can

from drivers.screwdriver import codec
from drivers.screwdriver.bus import open_bus
from drivers.screwdriver.driver import ScrewdriverDriver
from drivers.screwdriver.emulator import ScrewdriverEmulator

REPO = Path(__file__).resolve().parents[2]
GROUP = "239.74.163.2"
NETNS_SETUP = "ip link set lo up; ip link set lo multicast on; ip route add 239.0.0.0/8 dev lo"
ECHO_REQ, ECHO_REP = 0x100, 0x101


def _median_us(samples: list[float]) -> float:
    return statistics.median(samples) * 1e6


def raw_virtual(repeat: int) -> float:
    a, b = open_bus("virtual", "bench-raw"), open_bus("virtual", "bench-raw")
    msg = can.Message(arbitration_id=ECHO_REQ, data=bytes(8), is_extended_id=False)
    rep = can.Message(arbitration_id=ECHO_REP, data=bytes(8), is_extended_id=False)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        a.send(msg)
        b.recv(0)
        b.send(rep)
        a.recv(0)
        times.append(time.perf_counter() - t0)
    a.shutdown()
    b.shutdown()
    return _median_us(times)


def virtual_stepped(repeat: int) -> float:
    a, b = open_bus("virtual", "bench-step"), open_bus("virtual", "bench-step")
    emu = ScrewdriverEmulator(b, record_frames=False)
    emu.step(0.0)
    while a.recv(0) is not None:  # the first cyclic frames
        pass
    times = []
    for i in range(repeat):
        t0 = time.perf_counter()
        frame_id, data = codec.encode_command(seq=i & 0xFF, enable=True)
        a.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        emu.step(0.0)
        reply = a.recv(0)
        status = codec.decode(reply.arbitration_id, reply.data)
        times.append(time.perf_counter() - t0)
        assert isinstance(status, codec.Status) and status.seq_echo == i & 0xFF
    a.shutdown()
    b.shutdown()
    return _median_us(times)


def virtual_thread(repeat: int) -> float:
    a, b = open_bus("virtual", "bench-thread"), open_bus("virtual", "bench-thread")
    emu = ScrewdriverEmulator(b, record_frames=False)
    stop = threading.Event()
    th = threading.Thread(target=emu.run, kwargs={"stop": stop}, daemon=True)
    th.start()
    drv = ScrewdriverDriver(a, record_frames=False)
    rtts = [drv.ping(timeout_s=0.5) for _ in range(repeat)]
    stop.set()
    th.join(5)
    a.shutdown()
    b.shutdown()
    ok = [r for r in rtts if r is not None]
    return _median_us(ok)


def stepped_cost(jobs: int) -> tuple[float, float, float]:
    a, b = open_bus("virtual", "bench-cost"), open_bus("virtual", "bench-cost")
    emu = ScrewdriverEmulator(b, seed=0, record_frames=False)
    drv = ScrewdriverDriver(a, record_frames=False)
    n, steps, wall = 0, 0, 0.0
    for j in range(jobs):
        emu.engage(f"s{j}", "normal")
        job = drv.begin_unscrew(f"s{j}", turns=3.0, t=n * 0.01)
        while job.outcome is None:
            n += 1
            t0 = time.perf_counter()
            drv.step(n * 0.01)
            emu.step(n * 0.01)
            wall += time.perf_counter() - t0
            steps += 1
    idle_wall, idle_steps = 0.0, 500
    for _ in range(idle_steps):
        n += 1
        t0 = time.perf_counter()
        drv.step(n * 0.01)
        emu.step(n * 0.01)
        idle_wall += time.perf_counter() - t0
    a.shutdown()
    b.shutdown()
    return wall / steps * 1e6, steps * 0.01 / wall, idle_wall / idle_steps * 1e6


def _netns_problem() -> str | None:
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return f"`{tool}` not found"
    r = subprocess.run(["unshare", "-n", "sh", "-c", f"set -e; {NETNS_SETUP}"], capture_output=True, text=True)
    return None if r.returncode == 0 else f"no network namespace: {r.stderr.strip()}"


def udp_cross_process(repeat: int) -> dict[str, Any]:
    problem = _netns_problem()
    if problem is not None:
        return {"udp_raw_us": None, "udp_ping_us": None, "udp_note": problem}
    cmd = f"{NETNS_SETUP}; {sys.executable} -m twin.perf.can --udp-child --repeat {repeat}"
    r = subprocess.run(["unshare", "-n", "sh", "-c", cmd], cwd=REPO, capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        return {"udp_raw_us": None, "udp_ping_us": None, "udp_note": r.stderr.strip().splitlines()[-1:]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def _echo_server(duration: float) -> None:
    bus = open_bus("udp_multicast", GROUP)
    rep = can.Message(arbitration_id=ECHO_REP, data=bytes(8), is_extended_id=False)
    t_end = time.monotonic() + duration
    print("echo ready", file=sys.stderr, flush=True)
    while time.monotonic() < t_end:
        m = bus.recv(0.1)
        if m is not None and m.arbitration_id == ECHO_REQ:
            bus.send(rep)
    bus.shutdown()


def _spawn(args: list[str]) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, *args], cwd=REPO, stderr=subprocess.PIPE, text=True)
    if "ready" not in p.stderr.readline():
        raise RuntimeError(f"{args}: did not start")
    return p


def _udp_child(repeat: int) -> dict[str, Any]:
    """Runs inside the namespace: raw echo baseline, then driver ping against the emulator process."""
    echo = _spawn(["-m", "twin.perf.can", "--echo-server", "60"])
    bus = open_bus("udp_multicast", GROUP)
    req = can.Message(arbitration_id=ECHO_REQ, data=bytes(8), is_extended_id=False)
    times = []
    while len(times) < repeat + 20:
        t0 = time.perf_counter()
        bus.send(req)
        while (m := bus.recv(0.5)) is not None and m.arbitration_id != ECHO_REP:
            pass
        if m is not None:
            times.append(time.perf_counter() - t0)
    echo.terminate()
    echo.wait(10)
    raw = _median_us(times[20:])  # the first answers include the multicast join
    emu = _spawn(
        ["-m", "drivers.screwdriver.emulator", "--bus", "udp_multicast", "--channel", GROUP, "--duration", "120"]
    )
    drv = ScrewdriverDriver(bus, record_frames=False)
    t_ready = time.monotonic()
    while drv.ping(0.05) is None and time.monotonic() - t_ready < 5:
        pass
    rtts = [drv.ping(0.5) for _ in range(repeat)]
    emu.terminate()
    emu.wait(10)
    bus.shutdown()
    ok = [r for r in rtts if r is not None]
    return {"udp_raw_us": raw, "udp_ping_us": _median_us(ok), "udp_answered": len(ok), "udp_sent": repeat}


def bench_can(repeat: int = 2000) -> dict:
    """All figures as a dict (for ``twin bench``)."""
    from rich.progress import Progress

    with Progress(transient=True) as progress:
        task = progress.add_task("CAN round trips", total=5)
        raw = raw_virtual(repeat)
        progress.advance(task)
        stepped = virtual_stepped(repeat)
        progress.advance(task)
        thread = virtual_thread(max(200, repeat // 10))
        progress.advance(task)
        cost, rtf, idle = stepped_cost(5)
        progress.advance(task)
        udp = udp_cross_process(max(200, repeat // 10))
        progress.advance(task)
    res: dict[str, Any] = {
        "raw_virtual_us": raw,
        "virtual_stepped_us": stepped,
        "virtual_stepped_ratio": stepped / raw,
        "virtual_thread_us": thread,
        "step_cost_us": cost,
        "idle_step_cost_us": idle,
        "stepped_rtf": rtf,
        **udp,
    }
    if res.get("udp_raw_us") and res.get("udp_ping_us"):
        res["udp_ping_ratio"] = res["udp_ping_us"] / res["udp_raw_us"]
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=2000)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--udp-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--echo-server", type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.echo_server is not None:
        _echo_server(args.echo_server)
        return
    if args.udp_child:
        print(json.dumps(_udp_child(args.repeat)))
        return
    res = bench_can(args.repeat)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    for k, v in res.items():
        print(f"{k:22s} {v:.2f}" if isinstance(v, float) else f"{k:22s} {v}")


if __name__ == "__main__":
    main()
