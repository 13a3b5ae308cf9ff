"""rhc-v1 decision latency and cnn-v1 accuracy / inference time.

Run: ``.venv/bin/python -m benchmarks.bench_rhc [--episodes K] [--scenes N] [--twin-seeds S] [--json]``;
``bench_rhc()`` returns the same numbers as a dict for ``twin bench``.

Latency is the wall time of ``decide`` over whole episodes in the kinematic
evaluator, with ``greedy-v1`` measured in the same run as the baseline. The
p50/p99 columns replay each episode's states on fresh planners (first-round
precomputation included) and keep each decision's fastest replay, which
removes pre-emption on a shared machine; ``raw`` columns are the times as
they happened in the episode.
The CNN is scored on freshly generated FMU scenes (a seed the shipped
weights never saw) against rule-v1 on the same scenes, and both predictors
on the stand-by moves of the twin's own runs (``twin_rounds``).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from planner.domain import CellSpec, Product, Task
from planner.evaluator import evaluate
from planner.registry import make


def random_product(n: int, seed: int, mode: str = "sequential") -> Product:
    """A seeded random product: n tasks on the table, sparse precedence, a few hazardous/rusted ones."""
    rng = np.random.default_rng(seed)
    tasks = []
    for i in range(n):
        after = tuple(str(j) for j in range(max(0, i - 8), i) if rng.random() < 0.08)
        hazardous = bool(rng.random() < 0.1)
        tasks.append(Task(
            id=str(i), name=f"task {i}", kind="screw" if rng.random() < 0.7 else "part",
            position=(float(rng.uniform(0.3, 0.6)), float(rng.uniform(-0.2, 0.2)), float(rng.uniform(0.0, 0.1))),
            condition="rusted" if (not hazardous and rng.random() < 0.1) else "normal",
            hazardous=hazardous, human_time=float(rng.uniform(4, 12)), robot_time=float(rng.uniform(5, 15)),
            after=after))
    return Product(f"random{n}", tuple(tasks), CellSpec(mode=mode))


class _Recorder:
    """Wraps a planner and keeps every state it is asked about."""

    def __init__(self, planner) -> None:
        self.planner, self.states = planner, []
        self.id = getattr(planner, "id", "planner")

    def decide(self, state):
        self.states.append(state)
        return self.planner.decide(state)

    def observe(self, event) -> None:
        self.planner.observe(event)


def _latencies(product: Product, planner_id: str, config: dict[str, Any], episodes: int,
               repeats: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Per-decision wall times (ms): as measured in the episode, and the minimum over ``repeats`` replays.

    A replay runs a fresh planner over the episode's recorded states, so its
    first-round precomputation is included; the minimum over replays removes
    pre-emption by other processes on a shared machine.
    """
    raw: list[float] = []
    best: list[float] = []
    for ep in range(episodes):
        rec = _Recorder(make(planner_id, product, {"seed": ep, **config}))
        res = evaluate(product, rec, planner_id=planner_id, seed=ep)
        raw += [r["latency_ms"] for r in res.rounds]
        per = np.full(len(rec.states), np.inf)
        for _ in range(repeats):
            planner = make(planner_id, product, {"seed": ep, **config})
            for i, st in enumerate(rec.states):
                t0 = time.perf_counter()
                planner.decide(st)
                per[i] = min(per[i], (time.perf_counter() - t0) * 1e3)
        best += per.tolist()
    return np.asarray(raw), np.asarray(best)


def _stats(lat: tuple[np.ndarray, np.ndarray]) -> dict[str, float]:
    raw, best = lat
    return {"p50_ms": float(np.percentile(best, 50)), "p99_ms": float(np.percentile(best, 99)),
            "max_ms": float(best.max()), "raw_p50_ms": float(np.percentile(raw, 50)),
            "raw_p99_ms": float(np.percentile(raw, 99)), "decisions": int(len(best))}


def latency(episodes: int = 30) -> dict[str, Any]:
    from twin.core.scenario import load

    hdd = load("hdd").product
    big = random_product(50, seed=50)
    rows: dict[str, Any] = {}
    base = _stats(_latencies(hdd, "greedy-v1", {}, episodes))
    rows["hdd greedy-v1 (baseline)"] = base
    for n in (3, 4, 5):
        s = _stats(_latencies(hdd, "rhc-v1", {"horizon": n}, episodes))
        s["p50_vs_greedy"] = s["p50_ms"] / base["p50_ms"]
        rows[f"hdd rhc-v1 N={n}"] = s
    s = _stats(_latencies(hdd, "rhc-v1", {"horizon": 3, "predictor": "rule-v1"}, episodes))
    s["p50_vs_greedy"] = s["p50_ms"] / base["p50_ms"]
    rows["hdd rhc-v1 N=3 rule-v1"] = s
    big_eps = max(2, episodes // 10)
    base50 = _stats(_latencies(big, "greedy-v1", {}, big_eps))
    rows["random50 greedy-v1 (baseline)"] = base50
    for n in (3,):
        s = _stats(_latencies(big, "rhc-v1", {"horizon": n}, big_eps))
        s["p50_vs_greedy"] = s["p50_ms"] / base50["p50_ms"]
        rows[f"random50 rhc-v1 N={n}"] = s
    return rows


def _no_fmu() -> dict[str, str] | None:
    """``{"skipped": why}`` where no human-motion FMU is found (``twin.core.components.human.fmu_path``), else None."""
    from twin.core.components.human import HumanFMUError, fmu_path

    try:
        fmu_path()
    except HumanFMUError as exc:
        return {"skipped": str(exc)}
    return None


def cnn(scenes: int = 3000, seed: int = 20261212) -> dict[str, Any]:
    """cnn-v1 (shipped weights) vs rule-v1 on fresh FMU scenes; single-image inference time."""
    import torch

    from planner.predictor.cnn import CNNPredictor, to_tensor
    from planner.predictor.train import predict_labels
    from twin.apps.predictor_data import generate

    if (missing := _no_fmu()) is not None:
        return missing
    data = generate(scenes, seed)
    pred = CNNPredictor.load()
    torch.set_num_threads(1)
    labels = predict_labels(pred.model, data.images)
    times = []
    with torch.inference_mode():
        for i in range(300):
            x = to_tensor(data.images[i % scenes][None])
            t0 = time.perf_counter()
            pred.model(x)
            times.append(time.perf_counter() - t0)
    acc = float((labels == data.labels).mean())
    rule = float((data.rule_labels == data.labels).mean())
    return {"scenes": scenes, "cnn_v1_accuracy": acc, "rule_v1_accuracy": rule, "points_above_rule": 100 * (acc - rule),
            "noise_ceiling": float((data.intended == data.labels).mean()),
            "inference_ms_p50": float(np.median(times) * 1e3), "inference_ms_p99": float(np.percentile(times, 99) * 1e3)}


def twin_rounds(seeds: int = 2, planners: tuple[str, ...] = ("greedy-v1", "rhc-v1"),
                scenarios: tuple[str, ...] | None = None) -> dict[str, Any]:
    """rule-v1 and cnn-v1 judged on the stand-by moves the twin's own human makes.

    Every shipped scenario runs in the full twin (MuJoCo, FMU, CAN; no logs) with
    each planner and seed. Whenever a task goes to the human, both predictors see
    the same cell state; when the FMU's hand picks its stand-by point, each is
    scored against the sector it actually moved in. The FMU's rule counts show
    how often the comfort rule (away from the robot) decided the move, which is
    where rule-v1 and the FMU agree by construction.
    """
    from planner.predictor import make_predictor
    from twin.core.components.ledger import TaskLedger
    from twin.core.config import resolve
    from twin.core.orchestrator import Twin
    from twin.core.scenario import load, shipped_names

    if (missing := _no_fmu()) is not None:
        return missing
    rows: list[dict[str, Any]] = []

    class ShadowLedger(TaskLedger):
        """Both predictors see each human dispatch; the stand-by the FMU then picks scores them."""

        def dispatch(self, a, t, predicted, predicted_dir) -> None:
            if a.worker == "human":
                st = self.cell_state(t)
                self.shadow = {k: p.predict(st, a.task, self.product).direction for k, p in self.shadows.items()}
            super().dispatch(a, t, predicted, predicted_dir)

        def standby_reached(self, t, hout) -> None:
            rows.append({"scenario": self.product.name, "fmu_rule": int(hout.standby_rule),
                         "moved": int(hout.standby_direction), **self.shadow})
            super().standby_reached(t, hout)

    class ShadowTwin(Twin):
        LEDGER = ShadowLedger

    names = scenarios or tuple(shipped_names())
    for name in names:
        sc = load(name)
        for planner in planners:
            for seed in range(seeds):
                _, cfg = resolve(sc, planner=planner, predictor="rule-v1" if planner == "rhc-v1" else "none",
                                 seed=seed, logging=False, rerun=False)
                twin = ShadowTwin(sc, cfg)
                twin.ledger.shadows = {k: make_predictor(k, sc.product) for k in ("rule-v1", "cnn-v1")}
                twin.run()
    n = len(rows)
    acc = {k: sum(r[k] == r["moved"] for r in rows) / max(n, 1) for k in ("rule-v1", "cnn-v1")}
    away = sum(r["fmu_rule"] == 1 for r in rows) / max(n, 1)
    return {"stand_by_moves": n, "runs": len(names) * len(planners) * seeds,
            "rule_v1_accuracy": acc["rule-v1"], "cnn_v1_accuracy": acc["cnn-v1"], "comfort_rule_share": away}


def bench_rhc(episodes: int = 30, scenes: int = 3000, twin_seeds: int = 0) -> dict[str, Any]:
    res = {"latency": latency(episodes), "cnn": cnn(scenes)}
    if twin_seeds:
        res["twin_rounds"] = twin_rounds(twin_seeds)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--scenes", type=int, default=3000)
    ap.add_argument("--twin-seeds", type=int, default=2,
                    help="seeds per shipped scenario and planner for the in-twin predictor check (0: skip)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    res = bench_rhc(a.episodes, a.scenes, a.twin_seeds)
    if a.json:
        print(json.dumps(res, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title="rhc-v1 decision latency (ms)")
    for c in ("case", "p50", "p99", "max", "raw p50", "raw p99", "decisions", "p50 / greedy"):
        t.add_column(c)
    for name, s in res["latency"].items():
        t.add_row(name, f"{s['p50_ms']:.3f}", f"{s['p99_ms']:.3f}", f"{s['max_ms']:.3f}", f"{s['raw_p50_ms']:.3f}",
                  f"{s['raw_p99_ms']:.3f}", str(s["decisions"]),
                  f"{s['p50_vs_greedy']:.1f}x" if "p50_vs_greedy" in s else "-")
    Console().print(t)
    Console().print(res["cnn"])
    if "twin_rounds" in res:
        Console().print(res["twin_rounds"])


if __name__ == "__main__":
    main()
