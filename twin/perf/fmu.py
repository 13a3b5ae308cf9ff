"""Round-trip cost of the human-motion FMU: set inputs, doStep, get outputs.

Three paths, measured in the same run so their ratios mean something:

* ``ctypes``: fmpy's typed ctypes functions called directly with preallocated
  arrays (no Python wrapper; what the install notes measured as 2.1 us);
* ``fmu2slave``: fmpy's ``FMU2Slave.setReal`` / ``doStep`` / ``getReal``;
* ``human_fmu``: :class:`twin.core.components.human.HumanFMU` ``set_inputs`` / ``do_step`` /
  ``outputs`` (which returns all 15 outputs, reals and integers, as a
  NamedTuple; its inner loop calls untyped function pointers with ready-made
  ctypes arguments, so it can beat the ``ctypes`` path).

Each path sets the three robot coordinates and reads the hand position (the
adapter reads every output).  Run ``python benchmarks/bench_fmu.py [--json] [-n N]``;
``twin bench`` can call :func:`bench_round_trip`.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import fmpy
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference
from fmpy.model_description import read_model_description

from twin.core.components.human import HumanFMU, fmu_path

H = 0.01
ROBOT = ("robot_x", "robot_y", "robot_z")
HAND = ("hand_x", "hand_y", "hand_z")


def _robot(n: int) -> tuple[float, float, float]:
    return (0.3 + 1e-5 * (n % 100), -0.25, 0.3)


def _make_slave(path: Path) -> tuple[FMU2Slave, str, dict[str, int]]:
    md = read_model_description(str(path))
    unzipdir = fmpy.extract(str(path))
    slave = FMU2Slave(
        guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench"
    )
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave.setReal([vr["target_x"], vr["target_y"], vr["target_z"]], [0.4, 0.1, 0.02])
    slave.setInteger([vr["command"]], [1])
    return slave, unzipdir, vr


def _time_fmu2slave(path: Path, n: int) -> float:
    slave, unzipdir, vr = _make_slave(path)
    try:
        in_vr = [vr[k] for k in ROBOT]
        out_vr = [vr[k] for k in HAND]
        t0 = time.perf_counter()
        for i in range(n):
            slave.setReal(in_vr, list(_robot(i)))
            slave.doStep(i * H, H)
            slave.getReal(out_vr)
        return (time.perf_counter() - t0) / n * 1e6
    finally:
        slave.terminate()
        slave.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)


def _time_ctypes(path: Path, n: int) -> float:
    slave, unzipdir, vr = _make_slave(path)
    try:
        f = slave._functions  # the raw ctypes layer: the floor for any Python master
        set_real, do_step, get_real = f["fmi2SetReal"], f["fmi2DoStep"], f["fmi2GetReal"]
        c = slave.component
        in_vr = (fmi2ValueReference * 3)(*(vr[k] for k in ROBOT))
        out_vr = (fmi2ValueReference * 3)(*(vr[k] for k in HAND))
        in_val = (fmi2Real * 3)()
        out_val = (fmi2Real * 3)()
        t0 = time.perf_counter()
        for i in range(n):
            in_val[0], in_val[1], in_val[2] = _robot(i)
            if set_real(c, in_vr, 3, in_val) or do_step(c, i * H, H, 1) or get_real(c, out_vr, 3, out_val):
                raise RuntimeError("FMI call failed")
        return (time.perf_counter() - t0) / n * 1e6
    finally:
        slave.terminate()
        slave.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)


def _time_human_fmu(path: Path, n: int) -> float:
    with HumanFMU(path, "bench", inputs={"target": (0.4, 0.1, 0.02), "command": 1}) as h:
        t0 = time.perf_counter()
        for i in range(n):
            x, y, z = _robot(i)
            h.set_inputs(robot_x=x, robot_y=y, robot_z=z)
            h.do_step(i * H, H)
            h.outputs()
        return (time.perf_counter() - t0) / n * 1e6


def bench_round_trip(n: int = 10000, repeats: int = 5) -> dict[str, Any]:
    """Microseconds per set + doStep + get round trip, best of ``repeats`` runs of ``n`` steps.

    Returns:
        ``{"n", "repeats", "ctypes_us", "fmu2slave_us", "human_fmu_us",
        "human_fmu_vs_fmu2slave", "human_fmu_vs_ctypes"}``; the ratios divide
        times measured in this same call.
    """
    path = fmu_path()
    paths = (_time_ctypes, _time_fmu2slave, _time_human_fmu)
    best = [float("inf")] * len(paths)
    # Interleaved so that a busy moment on a shared machine hits every path alike.
    for _ in range(repeats):
        for i, fn in enumerate(paths):
            best[i] = min(best[i], fn(path, n))
    ct, fs, hf = best
    return {
        "benchmark": "fmu_round_trip",
        "n": n,
        "repeats": repeats,
        "ctypes_us": round(ct, 3),
        "fmu2slave_us": round(fs, 3),
        "human_fmu_us": round(hf, 3),
        "human_fmu_vs_fmu2slave": round(hf / fs, 3),
        "human_fmu_vs_ctypes": round(hf / ct, 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=10000, help="steps per timed run (default 10000)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per path; the best counts")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.n < 1 or args.repeats < 1:
        print("bench_fmu.py: error: -n and --repeats must be >= 1", file=sys.stderr)
        return 2
    r = bench_round_trip(args.n, args.repeats)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"FMU round trip (set 3 reals + doStep + get), best of {r['repeats']} x {r['n']} steps")
    print(f"  typed ctypes       {r['ctypes_us']:8.2f} us")
    print(f"  FMU2Slave          {r['fmu2slave_us']:8.2f} us")
    print(f"  HumanFMU           {r['human_fmu_us']:8.2f} us   (all 15 outputs)")
    print(f"  HumanFMU/FMU2Slave {r['human_fmu_vs_fmu2slave']:8.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
