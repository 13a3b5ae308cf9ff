"""Robot cell speed: physics step (full cell vs bare arm), IK, Ruckig update, tracking.

    python -m benchmarks.bench_cell [--steps N] [--json] [--plot PNG]

* ``mj_step``: microseconds per 2 ms step, a Python loop over ``mujoco.mj_step``,
  for the full cell (toybox) and for the bare UR5 from the same URDF with the
  same servos, measured in the same run; the ratio is full / bare.
* IK: milliseconds per tool-down target (approach poses and task points of
  toybox and hdd, seeded multi-start as the executor calls it).
* Ruckig: microseconds per ``JointMotion.update`` (the online step at 2 ms:
  trajectory clock + sampling), against a plain 6-DoF Ruckig online
  ``update`` toward the same target in the same run.
* Tracking: worst MuJoCo-vs-reference error over a whole toybox pass (tool
  action shortened to 0.2 s per screw).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import mujoco
import numpy as np
from rich.progress import Progress

from twin.core.cell.description import HOME_Q, JOINT_NAMES
from twin.core.cell.kinematics import Kinematics
from twin.core.cell.motion import UR5_LIMITS, JointMotion
from twin.core.cell.scene import KP, KV, TIMESTEP, Cell, arm_spec
from twin.core.cell.task_executor import RobotTaskExecutor, TimedToolAction
from twin.core.scenario import load


def _bare_arm() -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = arm_spec()
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for name, kp in zip(JOINT_NAMES, KP, strict=True):
        spec.add_actuator(name=f"pos_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT).set_to_position(kp=kp)
    for name, kv in zip(JOINT_NAMES, KV, strict=True):
        spec.add_actuator(name=f"vel_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT).set_to_velocity(kv=kv)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:6] = HOME_Q
    data.ctrl[:6] = HOME_Q
    return model, data


def _us_per_step(model: mujoco.MjModel, data: mujoco.MjData, steps: int) -> float:
    for _ in range(200):
        mujoco.mj_step(model, data)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - t0) / steps * 1e6


def bench_step(steps: int = 20_000) -> dict:
    cell = Cell(load("toybox").product)
    arm = _bare_arm()
    # Alternate the two, best of five each: a shared machine's noise hits both alike.
    full = bare = float("inf")
    for _ in range(5):
        full = min(full, _us_per_step(cell.model, cell.data, steps))
        bare = min(bare, _us_per_step(*arm, steps))
    return {"full_cell_us": full, "bare_arm_us": bare, "ratio_full_over_bare": full / bare,
            "full_cell_realtime_x": TIMESTEP * 1e6 / full}


def bench_ik() -> dict:
    kin = Kinematics()
    times, q = [], kin.home.copy()
    for name in ("toybox", "hdd"):
        for task in load(name).product.tasks:
            p = np.asarray(task.position)
            for target in (p + [0, 0, 0.10], p):
                t0 = time.perf_counter()
                r = kin.solve_down(target, q)
                times.append(time.perf_counter() - t0)
                q = r.q
    return {"targets": len(times), "median_ms": statistics.median(times) * 1e3, "max_ms": max(times) * 1e3}


def bench_ruckig(cycles: int = 20_000) -> dict:
    from ruckig import InputParameter, OutputParameter, Ruckig

    kin = Kinematics()
    a = kin.home
    b = kin.solve_down([0.55, 0.2, 0.05], a).q
    motion = JointMotion(kin, a, ee_speed=None)
    per = []
    t_plan = time.perf_counter()
    motion.plan(b)
    plan_ms = (time.perf_counter() - t_plan) * 1e3
    for n in range(cycles):
        if motion.finished:
            motion.plan(a if n % 2 else b)
        t0 = time.perf_counter()
        motion.update(1.0 if (n // 500) % 3 else 0.3)
        per.append(time.perf_counter() - t0)
    otg, inp, out = Ruckig(6, TIMESTEP), InputParameter(6), OutputParameter(6)
    inp.current_position, inp.target_position = list(a), list(b)
    inp.max_velocity, inp.max_acceleration = list(UR5_LIMITS.velocity), list(UR5_LIMITS.acceleration)
    inp.max_jerk = list(UR5_LIMITS.jerk)
    raw = []
    for n in range(cycles):
        t0 = time.perf_counter()
        if otg.update(inp, out).name == "Finished":
            inp.target_position = list(a if n % 2 else b)
        out.pass_to_input(inp)
        raw.append(time.perf_counter() - t0)
    med, raw_med = statistics.median(per) * 1e6, statistics.median(raw) * 1e6
    return {"update_median_us": med, "update_p99_us": sorted(per)[int(0.99 * len(per))] * 1e6,
            "raw_ruckig6_update_median_us": raw_med, "ratio_update_over_raw": med / raw_med, "plan_ms": plan_ms}


def bench_tracking() -> dict:
    product = load("toybox").product
    cell, kin = Cell(product), Kinematics(product.cell.robot_base)
    ex = RobotTaskExecutor(cell, kin)
    worst_tcp = worst_q = 0.0
    contacts = 0
    for task in product.tasks:
        status = ex.start(task, TimedToolAction(0.2))
        while status.busy:
            status = ex.step(cell.time)
            cell.step(1)
            ref = ex.motion.last.q
            worst_q = max(worst_q, float(np.max(np.abs(cell.joint_positions() - ref))))
            worst_tcp = max(worst_tcp, float(np.linalg.norm(cell.tcp_position() - kin.tcp_position(ref))))
            contacts += len(cell.contacts())
    return {"tasks": len(product.tasks), "sim_s": cell.time, "worst_tcp_mm": worst_tcp * 1e3,
            "worst_joint_mrad": worst_q * 1e3, "contact_steps": contacts}


def plot_stop_and_resume(path: str) -> str:
    """PNG: one toybox screw with a safety stop mid-approach (override, TCP speed, tracking)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    product = load("toybox").product
    cell, kin = Cell(product), Kinematics(product.cell.robot_base)
    ex = RobotTaskExecutor(cell, kin)
    status = ex.start(product.task("5"), TimedToolAction(1.0))
    rows = []
    while status.busy:
        t = cell.time
        override = 0.0 if 1.0 <= t < 2.5 else (0.4 if 2.5 <= t < 3.5 else 1.0)
        status = ex.step(t, override)
        cell.step(1)
        ref = ex.motion.last
        rows.append((cell.time, override, ref.override, ex.motion.tcp_speed(),
                     float(np.linalg.norm(cell.tcp_position() - kin.tcp_position(ref.q))), status.phase))
    t, cmd, r, v, err = (np.array([row[i] for row in rows]) for i in range(5))
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    ax[0].plot(t, cmd, label="override from the safety monitor")
    ax[0].plot(t, r, label="filtered (jerk-limited)")
    ax[0].set_ylabel("speed override")
    ax[0].legend(loc="lower right")
    ax[1].plot(t, v * 1e3)
    ax[1].axhline(product.cell.ee_speed * 1e3, color="r", ls="--", label="cap (001 Table 6)")
    ax[1].set_ylabel("TCP speed [mm/s]")
    ax[1].legend(loc="upper right")
    ax[2].plot(t, err * 1e3)
    ax[2].set_ylabel("tracking error [mm]")
    ax[2].set_xlabel("simulated time [s]")
    phases = [row[5] for row in rows]
    for i in range(1, len(phases)):
        if phases[i] != phases[i - 1]:
            for a in ax:
                a.axvline(t[i], color="0.7", lw=0.8)
            ax[0].text(t[i], 1.02, phases[i], fontsize=7, rotation=45)
    fig.suptitle("toybox screw 5: approach, descend, tool, retract with a safety stop")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def bench_cell(steps: int = 20_000, progress: Progress | None = None) -> dict:
    """All four figures, for ``twin bench``."""
    parts = (("mj_step", lambda: bench_step(steps)), ("ik", bench_ik), ("ruckig", bench_ruckig),
             ("tracking", bench_tracking))
    out = {}
    task = progress.add_task("bench cell", total=len(parts)) if progress else None
    for name, fn in parts:
        out[name] = fn()
        if progress is not None and task is not None:
            progress.advance(task)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--plot", metavar="PNG", help="also draw a stop-and-resume run into this PNG")
    args = ap.parse_args()
    if args.plot:
        print(f"wrote {plot_stop_and_resume(args.plot)}")
    with Progress(transient=True) as progress:
        res = bench_cell(args.steps, progress)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    s, i, r, t = res["mj_step"], res["ik"], res["ruckig"], res["tracking"]
    print(f"mj_step   full cell {s['full_cell_us']:.2f} us  bare arm {s['bare_arm_us']:.2f} us  "
          f"ratio {s['ratio_full_over_bare']:.2f}  ({s['full_cell_realtime_x']:.0f}x real time)")
    print(f"IK        {i['median_ms']:.2f} ms median, {i['max_ms']:.2f} ms max over {i['targets']} targets")
    print(f"Ruckig    update {r['update_median_us']:.2f} us median (p99 {r['update_p99_us']:.2f})  "
          f"raw 6-DoF {r['raw_ruckig6_update_median_us']:.2f} us  ratio {r['ratio_update_over_raw']:.2f}  "
          f"plan {r['plan_ms']:.2f} ms")
    print(f"tracking  worst TCP {t['worst_tcp_mm']:.4f} mm  worst joint {t['worst_joint_mrad']:.4f} mrad  "
          f"over {t['tasks']} tasks / {t['sim_s']:.1f} s simulated; contact steps {t['contact_steps']}")


if __name__ == "__main__":
    raise SystemExit(main())
