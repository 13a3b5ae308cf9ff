"""``twin bench``: performance figures as ratios against baselines measured in the same run.

The default set answers "how fast is the twin": real-time factor on ``hdd``
with full logging (MCAP + Rerun), with no logging, and bare ``mj_step`` of the
same compiled cell model, all in this process, plus the FMU round trip. Each
figure is the fastest of three runs, as the baseline is; next to the clock,
``twin.work`` counts what the event-driven and the lock-step master did
(macro steps run, MuJoCo steps, FMU doSteps, CAN exchanges), which no noisy
neighbour changes.
``--all`` adds every room's figure: decision latency per planner, kinematic
evaluator episodes per second, CAN round trip, MCAP messages per second and
sweep throughput with 1 and 2 workers.
"""

from __future__ import annotations

import json
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ProgressFn = Callable[[str], None]


def _twin_rtf(scenario: str, logging: bool, rerun: bool, seed: int = 0, planner: str = "greedy-v1",
              lockstep: bool = False, repeats: int = 3) -> dict[str, Any]:
    """The fastest of ``repeats`` identical runs, as the bare baseline is the fastest of three: on a shared
    machine the minimum is the run least disturbed by others (every wall time is kept in ``walls_s``)."""
    from twin.core.config import resolve
    from twin.core.orchestrator import Twin

    best: dict[str, Any] | None = None
    walls = []
    for _ in range(max(1, repeats)):
        sc, cfg = resolve(scenario, planner=planner, seed=seed, logging=logging, rerun=rerun, lockstep=lockstep)
        with tempfile.TemporaryDirectory() as tmp:
            twin = Twin(sc, cfg, out_dir=Path(tmp) if logging else None)
            measured = _time_body_check(twin)
            s = twin.run()
            cpu = twin.cpu_s  # from the first macro step to the closed logs, like the wall clock of rtf
        walls.append(s["wall_s"])
        # CPU seconds next to the wall clock: on a shared machine they say what the run itself cost.
        run = {"sim_s": s["sim_time_s"], "wall_s": s["wall_s"], "rtf": s["rtf"], "finished": s["finished"],
               "cpu_s": cpu, "rtf_cpu": s["sim_time_s"] / cpu if cpu > 0 else None, "makespan_s": s["makespan_s"],
               "work": s.get("work", {})}
        executed = max(1, run["work"].get("executed_steps", 1))
        # The whole-body check (SafetyComponent.measure: MuJoCo's distances, speeds of the closest pair), in CPU
        # seconds, per executed step and as a share of the run's CPU.
        run["body_check"] = {"cpu_s": measured[0], "calls": measured[1], "queries": twin.cell.proximity.queries,
                             "us_per_executed_step": measured[0] / executed * 1e6,
                             "share_of_run": measured[0] / cpu if cpu > 0 else None}
        if best is None or run["wall_s"] < best["wall_s"]:
            best = run
    assert best is not None
    best["walls_s"] = walls
    return best


def _time_body_check(twin) -> list:
    """Wrap the twin's whole-body measurement with a CPU-time counter: ``[seconds, calls]``, filled as it runs."""
    import time

    acc = [0.0, 0]
    inner = twin.safety.measure

    def measure(*args, **kwargs):
        t0 = time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            acc[0] += time.process_time() - t0
            acc[1] += 1

    twin.safety.measure = measure
    return acc


def _bare_mj_step(scenario: str, seconds: float) -> dict[str, Any]:
    """Bare physics of the same compiled cell: ``mj_step`` in a loop at 2 ms, nothing else."""
    import mujoco

    from twin.core.cell.scene import Cell
    from twin.core.scenario import load

    cell = Cell(load(scenario).product)
    n = int(round(seconds / cell.timestep))
    m, d = cell.model, cell.data
    for _ in range(500):  # warm caches, as the twin's own steps are warm
        mujoco.mj_step(m, d)
    wall = cpu = float("inf")
    for _ in range(3):  # best of three: the baseline should be the fastest physics can go here
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            mujoco.mj_step(m, d)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return {"sim_s": seconds, "wall_s": wall, "rtf": seconds / wall, "us_per_step": wall / n * 1e6,
            "cpu_s": cpu, "rtf_cpu": seconds / cpu}


def _mcap_rate(n: int = 20000) -> dict[str, Any]:
    from twin.core.events import Frame
    from twin.core.recorder.mcap_sink import McapSink

    positions = {str(i): (0.4 + 0.01 * i, 0.0, 0.02) for i in range(14)}
    with tempfile.TemporaryDirectory() as tmp:
        sink = McapSink(Path(tmp) / "bench.mcap", positions)
        sink.start({"scenario": {"name": "bench"}})
        poses = {f"link{i}": ((0.1 * i, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)) for i in range(8)}
        states = {k: "pending" for k in positions}
        t0 = time.perf_counter()
        for i in range(n):
            t = i * 0.05
            sink.frame(Frame(t, [0.0] * 6, poses, (0.3, 0.0, 0.3), 0.0, (0.7, 0.0, 0.1), 0.1, 0.15, 0.4, 0.2, 1.0, 0,
                             "idle", states))
            sink.kpi(t, {"separation_m": 0.4})
        wall = time.perf_counter() - t0
        sink.close()
    msgs = sink.messages
    return {"messages": msgs, "wall_s": wall, "messages_per_s": msgs / wall}


def _planner_latency(planners: list[str], scenario: str = "hdd", episodes: int = 5) -> dict[str, Any]:
    from planner.evaluator import run_planner
    from twin.core.scenario import load

    product = load(scenario).product
    out = {}
    for pid in planners:
        lat: list[float] = []
        t0 = time.perf_counter()
        for seed in range(episodes):
            res = run_planner(product, pid, seed=seed)
            lat += [r["latency_ms"] for r in res.rounds]
        lat.sort()
        out[pid] = {"p50_ms": statistics.median(lat), "p99_ms": lat[min(len(lat) - 1, int(0.99 * len(lat)))],
                    "episode_s": (time.perf_counter() - t0) / episodes}
    return out


def run_bench(all_figures: bool = False, progress: ProgressFn | None = None, scenario: str = "hdd",
              planner: str = "greedy-v1", lockstep: bool = True) -> dict[str, Any]:
    say = progress or (lambda _msg: None)
    res: dict[str, Any] = {"machine": {"python": platform.python_version(), "processor": platform.processor(),
                                       "cpus": __import__("os").cpu_count()}, "scenario": scenario}
    say("twin, full logging")
    full = _twin_rtf(scenario, logging=True, rerun=True, planner=planner)
    say("twin, MCAP only")
    mcap_only = _twin_rtf(scenario, logging=True, rerun=False, planner=planner)
    say("twin, no logging")
    bare_twin = _twin_rtf(scenario, logging=False, rerun=False, planner=planner)
    say("bare mj_step")
    # Bare lock-step physics of the whole run: every 2 ms step of the simulated time the twin covered.
    bare = _bare_mj_step(scenario, full["sim_s"])
    say("what-if: snapshot + restore, a branch against bare physics")
    from twin.perf.whatif import bench_whatif

    res["whatif"] = bench_whatif(scenario, planner)
    res["planner"] = planner
    res["twin"] = {
        "full_logging": full, "mcap_only": mcap_only, "no_logging": bare_twin, "bare_mj_step": bare,
        "ratio_full_to_bare": full["rtf"] / bare["rtf"], "ratio_nolog_to_bare": bare_twin["rtf"] / bare["rtf"],
        "ratio_full_to_nolog": full["rtf"] / bare_twin["rtf"],
        "cpu_ratio_full_to_bare": full["rtf_cpu"] / bare["rtf_cpu"],
        "cpu_ratio_nolog_to_bare": bare_twin["rtf_cpu"] / bare["rtf_cpu"],
    }
    if lockstep:
        say("twin, lock-step reference (full logging, no logging)")
        lf = _twin_rtf(scenario, logging=True, rerun=True, planner=planner, lockstep=True)
        ln = _twin_rtf(scenario, logging=False, rerun=False, planner=planner, lockstep=True)
        res["twin"]["lockstep"] = {
            "full_logging": lf, "no_logging": ln,
            "ratio_full_to_bare": lf["rtf"] / bare["rtf"], "ratio_nolog_to_bare": ln["rtf"] / bare["rtf"],
            "speedup_full": full["rtf"] / lf["rtf"], "speedup_nolog": bare_twin["rtf"] / ln["rtf"],
            "cpu_speedup_full": lf["cpu_s"] / full["cpu_s"], "cpu_speedup_nolog": ln["cpu_s"] / bare_twin["cpu_s"],
        }
        # The same runs counted in component steps: what the event-driven master saves, free of the noise of
        # a shared machine (each figure is lock-step's count over the event-driven one).
        ev_w, ls_w = bare_twin["work"], ln["work"]
        res["twin"]["work"] = {"event_driven": ev_w, "lockstep": ls_w,
                               "saving": {k: ls_w[k] / ev_w[k] for k in ("executed_steps", "physics_steps", "fmu_steps",
                                                                         "can_exchanges") if ev_w.get(k)}}
    say("FMU round trip")
    from twin.perf.fmu import bench_round_trip

    res["fmu"] = bench_round_trip(n=5000, repeats=3)
    if all_figures:
        from planner.registry import available_planners

        say("decision latency per planner")
        planners = [p for p in available_planners(evaluator=True) if p not in ("fixed-plan-v1",)]
        res["planner_latency"] = _planner_latency(planners)
        say("rhc-v1 horizons and the CNN predictor")
        from twin.perf.rhc import bench_rhc

        res["rhc"] = bench_rhc(episodes=10, scenes=500)
        say("kinematic evaluator")
        from twin.perf.evaluator import time_episode

        res["evaluator"] = time_episode("hdd", "greedy-v1", 300)
        say("CAN round trip")
        from twin.perf.can import bench_can

        res["can"] = bench_can(repeat=1000)
        say("MCAP messages per second")
        res["mcap"] = _mcap_rate()
        try:
            from twin.perf.sweep import bench_sweep
        except ImportError:
            res["sweep"] = {"skipped": "twin.experiment not available"}
        else:
            say("sweep episodes per minute, 1 and 2 workers")
            res["sweep"] = bench_sweep()
    return res


def table_rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(figure, value, ratio against its baseline) rows for the terminal table."""
    tw = res["twin"]
    rows = [
        ("bare mj_step (baseline)", f"{tw['bare_mj_step']['rtf']:.0f}x real time "
         f"({tw['bare_mj_step']['us_per_step']:.1f} us/step)", "1.00"),
        ("twin, no logging", f"{tw['no_logging']['rtf']:.0f}x real time", f"{tw['ratio_nolog_to_bare']:.2f}"),
        ("twin, MCAP only", f"{tw['mcap_only']['rtf']:.0f}x real time",
         f"{tw['mcap_only']['rtf'] / tw['bare_mj_step']['rtf']:.2f}"),
        ("twin, full logging (MCAP + Rerun)", f"{tw['full_logging']['rtf']:.0f}x real time",
         f"{tw['ratio_full_to_bare']:.2f}"),
        ("  same, in CPU seconds (no logging / full)", f"{tw['cpu_ratio_nolog_to_bare']:.2f} / "
         f"{tw['cpu_ratio_full_to_bare']:.2f}", "-"),
        ("  whole-body check, no logging (per executed step; share of the run's CPU)",
         f"{tw['no_logging']['body_check']['us_per_executed_step']:.0f} us",
         f"{tw['no_logging']['body_check']['share_of_run']:.2f}"),
    ]
    if "lockstep" in tw:
        ls = tw["lockstep"]
        rows.append(("lock-step twin, no logging / full", f"{ls['no_logging']['rtf']:.0f}x / "
                     f"{ls['full_logging']['rtf']:.0f}x real time",
                     f"{ls['ratio_nolog_to_bare']:.2f} / {ls['ratio_full_to_bare']:.2f}"))
        rows.append(("event-driven over lock-step, no logging / full", f"{ls['speedup_nolog']:.2f}x / "
                     f"{ls['speedup_full']:.2f}x", "-"))
    wi = res.get("whatif")
    if wi:
        rows.append(("what-if: snapshot + restore of the whole twin (fork_ms)",
                     f"{wi['fork_ms']:.3f} ms ({wi['snapshot_ms']:.3f} + {wi['restore_ms']:.3f})", "-"))
        rows.append(("what-if: a branch, recording off, against bare physics of its span (branch_ratio)",
                     f"{wi['branch_rtf']:.0f}x real time", f"{wi['branch_ratio']:.2f}"))
    work = tw.get("work")
    if work:
        e, lk = work["event_driven"], work["lockstep"]
        for key, label in (("executed_steps", "macro steps run"), ("physics_steps", "MuJoCo steps"),
                           ("fmu_steps", "FMU doStep calls"), ("can_exchanges", "CAN exchanges")):
            if e.get(key):
                rows.append((f"work: {label}, event-driven / lock-step", f"{e[key]} / {lk[key]}",
                             f"{lk[key] / e[key]:.1f}x fewer"))
    fmu = res["fmu"]
    base = fmu.get("fmu2slave_us")
    if base:
        rows.append(("FMU round trip, FMU2Slave (baseline)", f"{base:.2f} us", "1.00"))
        if fmu.get("human_fmu_us"):
            rows.append(("FMU round trip, HumanFMU", f"{fmu['human_fmu_us']:.2f} us",
                         f"{fmu['human_fmu_us'] / base:.2f}"))
    for pid, r in res.get("planner_latency", {}).items():
        rows.append((f"decision latency {pid} (hdd)", f"p50 {r['p50_ms']:.3f} ms, p99 {r['p99_ms']:.3f} ms", "-"))
    if "evaluator" in res:
        rows.append(("kinematic evaluator, hdd greedy", f"{res['evaluator']['episodes_per_s']:.0f} episodes/s "
                     f"({res['evaluator']['median_ms']:.3f} ms)", "-"))
    if "can" in res:
        can = res["can"]
        for k, v in can.items():
            if isinstance(v, (int, float)) and k.endswith("_us"):
                rows.append((f"CAN {k[:-3].replace('_', ' ')}", f"{v:.1f} us", "-"))
    if "mcap" in res:
        rows.append(("MCAP write", f"{res['mcap']['messages_per_s']:.0f} messages/s", "-"))
    sweep = res.get("sweep", {})
    if "episodes_per_min_1" in sweep:
        rows.append(("sweep, 1 worker (baseline)", f"{sweep['episodes_per_min_1']:.1f} episodes/min", "1.00"))
        rows.append(("sweep, 2 workers", f"{sweep['episodes_per_min_2']:.1f} episodes/min",
                     f"{sweep['episodes_per_min_2'] / sweep['episodes_per_min_1']:.2f}"))
    if "episodes_per_min_1_lockstep" in sweep:
        rows.append(("sweep, 1 worker, lock-step master", f"{sweep['episodes_per_min_1_lockstep']:.1f} episodes/min",
                     f"{sweep['speedup_1_over_lockstep']:.2f} (event-driven over it)"))
    return rows


def to_json(res: dict[str, Any]) -> str:
    def default(o):
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        return str(o)

    return json.dumps(res, indent=2, default=default)
