"""One sweep episode: a co-simulated twin run (or a kinematic-evaluator run) writing its bundle.

The bundle is ``logs/<sweep>/<episode>/``: ``summary.json`` always (the
twin's KPI object plus an ``episode`` block naming the grid point), and with
``mcap = true`` the run's ``run.mcap`` and ``can.log`` (``run.rrd`` with
``rerun = true``) -- the same files ``twin run`` writes, so ``twin review``
and ``twin compare`` read them unchanged.

An episode is *finished* when its ``summary.json`` parses, carries this
episode's identity, was not interrupted or ended by an error, and, where the
sweep asks for an MCAP log, the log is there. ``summary.json`` is written
last and atomically (temporary file, then rename), so a crash or a kill
leaves an unfinished episode, which a later run of the sweep repeats.
"""

from __future__ import annotations

import atexit
import json
import math
import time
from pathlib import Path
from typing import Any

from twin.core.components.state import EndReason
from twin.experiment.sweep import Episode

SUMMARY = "summary.json"


def _ended(summary: dict[str, Any], *kinds: EndReason) -> bool:
    try:
        return EndReason.of(summary.get("end_reason", "")) in kinds
    except ValueError:
        return False


def read_summary(out_dir: str | Path) -> dict[str, Any] | None:
    try:
        return json.loads((Path(out_dir) / SUMMARY).read_text())
    except (OSError, ValueError):
        return None


def is_finished(ep: Episode) -> bool:
    s = read_summary(ep.out_dir)
    if not isinstance(s, dict) or s.get("episode") != ep.identity():
        return False
    if s.get("interrupted") or _ended(s, EndReason.ERROR):
        return False
    return not (ep.mcap and not (Path(ep.out_dir) / "run.mcap").is_file())


def _write_summary(out_dir: Path, summary: dict[str, Any]) -> None:
    from twin.core.runlog import write_summary

    write_summary(out_dir, summary, default=_finite)


def _finite(o: Any) -> Any:
    if hasattr(o, "item"):  # numpy scalars
        return o.item()
    return str(o)


def _clean(v: Any) -> Any:
    """JSON has no infinity: an evaluator run without a close approach reports ``inf`` separation."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def run_episode(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one episode (a plain dict in and out, so any process pool or Ray worker can call it).

    Returns ``{"id", "status": "done" | "error", "wall_s", "error"}``; the
    KPIs are in the bundle's ``summary.json``.
    """
    ep = Episode.from_dict(spec)
    t0 = time.perf_counter()
    try:
        summary = _run_twin(ep) if ep.engine == "twin" else _run_evaluator(ep)
    except Exception as exc:  # noqa: BLE001 - one failed episode must not end the sweep; it is reported
        return {"id": ep.id, "status": "error", "wall_s": time.perf_counter() - t0,
                "error": f"{type(exc).__name__}: {exc}"}
    summary["episode"] = ep.identity()
    summary["engine"] = ep.engine
    _write_summary(Path(ep.out_dir), summary)
    status = "error" if summary.get("interrupted") or _ended(summary, EndReason.ERROR) \
        else "done"
    return {"id": ep.id, "status": status, "wall_s": time.perf_counter() - t0,
            "error": None if status == "done" else summary.get("end_reason")}


def _run_twin(ep: Episode) -> dict[str, Any]:
    from twin.core.config import resolve
    from twin.core.orchestrator import Twin

    # The in-process emulator on a virtual bus of its own (resolve's default): episodes never hear each other.
    sc, cfg = resolve(ep.scenario_ref, planner=ep.planner, predictor=ep.params.get("predictor"), seed=ep.seed,
                      mode=ep.params.get("mode"),
                      horizon=int(ep.params["horizon"]) if "horizon" in ep.params else None,
                      logging=ep.mcap, rerun=ep.mcap and ep.rerun, max_sim_time=ep.max_sim_time)
    out = Path(ep.out_dir)
    (out / SUMMARY).unlink(missing_ok=True)  # a stale summary must never mark a half-run episode finished
    policy = ep.params.get("supervisor", "none")
    if policy != "none":
        return dict(_run_supervised(Twin(sc, cfg, out_dir=out, run_id=ep.id), policy))
    twin = KEPT.take(sc, cfg, out, ep.id)
    try:
        summary = twin.run()
    except BaseException:
        twin.close()
        raise
    KEPT.keep(twin, summary)
    # The twin wrote its own summary.json; the sweep's, with the episode block, replaces it below.
    return dict(summary)


class KeptTwin:
    """Reset by restore: the worker keeps the twin of its last episode and, when the next one is the same
    scenario and configuration but for the planner, restores the snapshot taken before its first step instead
    of building another (Twin.rearm; the results are a new twin's, tests/twin/test_fork.py). One twin per
    worker process, released at exit."""

    def __init__(self) -> None:
        self.twin = None
        self.key: tuple | None = None
        self.initial = None

    @staticmethod
    def _key(sc, cfg) -> tuple:
        from dataclasses import asdict, replace

        same = replace(cfg, planner="", planner_config={})
        return (str(sc.path), json.dumps(sc.raw, sort_keys=True), json.dumps(asdict(same), sort_keys=True,
                                                                                default=str))

    def take(self, sc, cfg, out: Path, run_id: str):
        from twin.core.orchestrator import Twin

        key = self._key(sc, cfg)
        if self.twin is not None and key == self.key:
            twin, self.twin = self.twin, None
            return twin.rearm(self.initial, out_dir=out, run_id=run_id, planner=cfg.planner,
                              planner_config=dict(cfg.planner_config))
        self.release()
        twin = Twin(sc, cfg, out_dir=out, run_id=run_id)
        twin.keep_open = True
        self.key, self.initial = key, twin.snapshot()
        return twin

    def keep(self, twin, summary: dict[str, Any]) -> None:
        """Keep a twin that ended cleanly; close one that did not (an interrupt, an error, a full disk)."""
        clean = not summary.get("interrupted") and not _ended(summary, EndReason.ERROR, EndReason.INCOMPLETE)
        if clean:
            self.twin = twin
        else:
            twin.close()
            self.key = self.initial = None

    def release(self) -> None:
        if self.twin is not None:
            self.twin.close()
        self.twin = self.key = self.initial = None


KEPT = KeptTwin()
atexit.register(KEPT.release)


def _run_supervised(twin, policy_path: str) -> dict[str, Any]:
    """The episode under a scripted supervisor: the twin serves itself on a free loopback port, unpaced, every
    round waiting for the policy, which plays over the Foxglove WebSocket protocol from a thread of this process."""
    import threading

    from twin.live import LiveOptions, start
    from twin.live.policy import load_policy, supervise

    policy = load_policy(policy_path)
    server = start(twin, LiveOptions(port=0, speed=0.0, supervise=True, timeout_s=60.0, rerun_port=0))
    errors: list[BaseException] = []

    def play() -> None:
        try:
            supervise(f"ws://127.0.0.1:{server.port}", policy, say=lambda _s: None)
        except BaseException as exc:  # noqa: BLE001 - reported with the episode
            errors.append(exc)

    client = threading.Thread(target=play, name="supervisor", daemon=True)
    client.start()
    try:
        summary = twin.run()
    finally:
        server.stop()
        client.join(30)
    if errors:
        summary = {**summary, "end_reason": f"error: supervisor: {errors[0]}"}
    return summary


def _run_evaluator(ep: Episode) -> dict[str, Any]:
    from planner.evaluator import run_planner
    from twin.core.scenario import load, with_cell

    sc = load(ep.scenario_ref)
    if "mode" in ep.params:
        sc = with_cell(sc, mode=ep.params["mode"])
    config: dict[str, Any] = {"predictor": ep.params.get("predictor", sc.run.predictor)}
    if "horizon" in ep.params:
        config["horizon"] = int(ep.params["horizon"])
    t0 = time.perf_counter()
    res = run_planner(sc.product, ep.planner, seed=ep.seed, config=config, failures=ep.failures)
    wall = time.perf_counter() - t0
    s = {k: _clean(v) for k, v in res.to_json().items()}
    s["scenario"] = sc.name
    s["predictor"] = config["predictor"]
    s["mode"] = sc.product.cell.mode
    s["tasks_done"] = sum(1 for a in res.assignments if a.get("outcome") == "done")
    s["tasks_failed"] = sum(1 for a in res.assignments if a.get("outcome") != "done")
    s["planner_latency_ms"] = [r.get("latency_ms") for r in res.rounds if r.get("latency_ms") is not None]
    s["rounds"] = [{k: v for k, v in r.items() if k != "latency_ms"} for r in res.rounds]
    s["sim_time_s"] = res.makespan_s
    s["wall_s"] = round(wall, 6)
    s["interrupted"] = False
    s["end_reason"] = res.end_reason  # finished, deadlock or blocked, as the twin says it
    return s
