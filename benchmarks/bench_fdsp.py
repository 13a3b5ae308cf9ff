"""Benchmark and reproduction report for fdsp-v1 (003).

Usage::

    .venv/bin/python benchmarks/bench_fdsp.py [--out logs/bench_fdsp] [--episodes 100] [--seeds 5]

Writes ``report.md`` (numbers beside 003's), ``bench_fdsp.json`` and
``failures.png`` into ``--out``:

1. Re-planning time (003 Table 10): wall time of ``observe(TaskFailed)`` +
   the next ``decide`` on every shipped 003 product, measured in real
   episodes with hidden failures, next to ``greedy-v1``'s ``decide`` on the
   same states in the same run (ratio, not an absolute claim).
2. Examples 1a/1b (product_a) and 2a/2b (product_b): the steady-state
   planned sequence after ``--episodes`` products, per seed, and the mean
   position inside their layer of the parts whose CoF 003 raises.
3. Learning: failures per episode over the episodes for product_a with
   C1's CoF at 60-80 % (003 Fig. 4c), pure robotic vs learned handover.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from planner.baselines import GreedyPlanner  # noqa: E402
from planner.domain import TaskFailed  # noqa: E402
from planner.evaluator import evaluate  # noqa: E402
from planner.fdsp import FDSPPlanner, build_model, evolve, with_chance_of_failure  # noqa: E402
from twin.core.scenario import load  # noqa: E402

# 003 Table 10 (ms, Python, i7-7700): FDSPA on cases 1-5 (A 1a, A 1b, B 2a, B 2b, C).
PAPER_MS = {"product_a": (19.3631, 22.1930), "product_b": (87.411, 91.413), "product_c": (184.1068,)}
EXAMPLES = {
    "1a": ("product_a", {}),
    "1b": ("product_a", {"F1": (0.08, 0.12), "F2": (0.12, 0.20), "F3": (0.12, 0.20)}),  # 003 Table 5A
    "2a": ("product_b", {}),
    "2b": ("product_b", {"E1": (0.16, 0.40), "E2": (0.16, 0.40), "F": (0.16, 0.40)}),  # 003 Table 8A
}
WATCH = {"product_a": ("F2", "F3", "C3", "C5"), "product_b": ("E1", "E2", "F")}
PAPER_SEQ = {
    "1a": "F3 F4 F2 C5 C4 C3 F1 C1 C2 (Table 4, cycle 73)",
    "1b": "F4 F1 C2 C1 F3 F2 C3 C5 C4 (Table 6)",
    "2a": "E1 E2 H1 A1 A2 F B H2 C1 H3 C2 H4 D H5 G (Table 7E)",
    "2b": "H1 A1 A2 E2 E1 B H2 F C1 H3 C2 H4 D H5 G (Table 8D)",
}


class _Timed(FDSPPlanner):
    """fdsp-v1 that times each re-plan (failure observed + next decision) and a greedy decide on the same state."""

    def reset(self, product, config=None):
        super().reset(product, config)
        self.greedy = GreedyPlanner()
        self.greedy.reset(product, config)
        self._t_fail = None
        self.replan_ms: list[float] = []
        self.greedy_ms: list[float] = []

    def observe(self, event):
        if isinstance(event, TaskFailed):
            t0 = time.perf_counter()
            super().observe(event)
            self._t_fail = time.perf_counter() - t0
        else:
            super().observe(event)

    def decide(self, state):
        t0 = time.perf_counter()
        d = super().decide(state)
        dt = time.perf_counter() - t0
        if self._t_fail is not None:
            self.replan_ms.append((dt + self._t_fail) * 1e3)
            t1 = time.perf_counter()
            self.greedy.decide(state)
            self.greedy_ms.append((time.perf_counter() - t1) * 1e3)
            self._t_fail = None
        return d


def bench_latency(episodes: int) -> dict:
    out = {}
    for name in ("product_a", "product_b", "product_c"):
        product = load(name).product
        planner = _Timed()
        rep, gr = [], []
        for k in range(episodes):
            planner.reset(product, {"seed": 0})
            evaluate(product, planner, seed=k, failures=True, record_latency=False)
            rep += planner.replan_ms
            gr += planner.greedy_ms
        out[name] = {
            "parts": len(product.tasks), "replans": len(rep),
            "replan_ms_median": statistics.median(rep), "replan_ms_mean": statistics.fmean(rep),
            "replan_ms_p95": float(np.percentile(rep, 95)),
            "greedy_decide_ms_median": statistics.median(gr),
            "ratio_to_greedy": statistics.median(rep) / statistics.median(gr),
            "paper_ms": PAPER_MS[name],
        }
    return out


def _layer_positions(product, seq: list[str], watch) -> float:
    m = build_model(product)
    pos = []
    for t in watch:
        layer = m.layers[m.layer_of[product.index(t)]]
        members = [x for x in seq if product.index(x) in layer]
        pos.append(members.index(t) / max(1, len(members) - 1))  # 0 = first of its layer, 1 = last
    return float(np.mean(pos))


def bench_examples(episodes: int, seeds: int) -> dict:
    out = {}
    for ex, (name, cof) in EXAMPLES.items():
        product = with_chance_of_failure(load(name).product, cof)
        runs = []
        for seed in range(seeds):
            planner, records = evolve(product, episodes, seed)
            seq = planner.recommended()["planned"]["sequence"]
            ids = [t for t, _ in seq]
            runs.append({"seed": seed, "planned": " ".join(f"{t}:{d}" for t, d in seq),
                         "watch_layer_position": _layer_positions(product, ids, WATCH[name]),
                         "failures_per_episode": statistics.fmean(r["failures"] for r in records)})
        out[ex] = {"scenario": name, "cof": {k: list(v) for k, v in cof.items()}, "runs": runs,
                   "watch": WATCH[name],
                   "watch_layer_position_mean": statistics.fmean(r["watch_layer_position"] for r in runs)}
    return out


def bench_learning(episodes: int, seeds: int, out_dir: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    product = with_chance_of_failure(load("product_a").product, {"C1": (0.60, 0.80)})  # 003 Fig. 4c CoF
    modes = {"pure robotic (003)": {}, "learned handover (rate > 0.3)": {"handover_rate": 0.3}}
    res = {}
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for label, cfg in modes.items():
        curves = np.array([[r["failures"] for r in evolve(product, episodes, seed, cfg)[1]] for seed in range(seeds)],
                          dtype=float)
        mean = curves.mean(axis=0)
        q = max(1, episodes // 5)
        res[label] = {"first_5": float(mean[:5].mean()), "first_fifth": float(mean[:q].mean()),
                      "last_fifth": float(mean[-q:].mean()), "config": cfg}
        win = max(1, min(10, episodes))
        line, = ax.plot(np.arange(1, episodes + 1), mean, lw=0.6, alpha=0.5)
        ax.plot(np.arange(win, episodes + 1), np.convolve(mean, np.ones(win) / win, mode="valid"),
                color=line.get_color(), lw=1.8, label=f"{label} ({win}-episode mean)")
    # Expected failures per product when the robot attempts everything: sum E[p / (1 - p)], p ~ U(lo, hi).
    exp = 0.0
    for t in product.tasks:
        lo, hi = t.chance_of_failure
        ps = np.linspace(lo, hi, 101)
        exp += float(np.mean(ps / (1 - ps)))
    res["expected_pure_robotic"] = exp
    ax.axhline(exp, color="0.5", ls=":", label="expected, robot attempts all")
    ax.set_xlabel("episode")
    ax.set_ylabel(f"robot failures ({seeds}-seed mean)")
    ax.set_title("product_a, C1 CoF 60-80 % (003 Fig. 4c)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "failures.png", dpi=110)
    plt.close(fig)
    return res


def report(out_dir: Path, lat: dict, ex: dict, learn: dict, args) -> None:
    L = ["# fdsp-v1 benchmark and 003 reproduction", "",
         f"Command: `.venv/bin/python benchmarks/bench_fdsp.py --episodes {args.episodes} --seeds {args.seeds}`", "",
         "## Re-planning time (003 Table 10)", "",
         "Wall time of one re-plan (failure observed + next decision, incl. the full preview) in episodes with "
         "hidden failures; greedy-v1's decide on the same states in the same run for scale.", "",
         "| product | parts | re-plans | median ms | p95 ms | greedy-v1 median ms | ratio | 003 FDSPA ms |",
         "|---|---|---|---|---|---|---|---|"]
    for name, r in lat.items():
        L.append(f"| {name} | {r['parts']} | {r['replans']} | {r['replan_ms_median']:.3f} | {r['replan_ms_p95']:.3f} "
                 f"| {r['greedy_decide_ms_median']:.3f} | {r['ratio_to_greedy']:.1f} | "
                 f"{', '.join(f'{x:.1f}' for x in r['paper_ms'])} |")
    L += ["", "Target: <= 2 ms per re-plan on product_c (22 parts; 003: 184 ms).", "",
          "## Examples 1a/1b and 2a/2b (003 Tables 4-8)", "",
          "`layer position` = mean position of the watched parts inside their own layer of the planned "
          "steady-state sequence (0 = first, 1 = last), averaged over seeds. 003 reports that raising a part's "
          "CoF moves it (and what touches it) later.", ""]
    for k, e in ex.items():
        cof = ", ".join(f"{t} {lo:.0%}-{hi:.0%}" for t, (lo, hi) in e["cof"].items()) or "as shipped"
        L += [f"### Example {k} ({e['scenario']}, CoF {cof})", "",
              f"003: {PAPER_SEQ[k]}", "",
              f"Watched {', '.join(e['watch'])}: layer position {e['watch_layer_position_mean']:.2f}", "",
              "| seed | planned steady-state sequence | watched layer position | failures/episode |",
              "|---|---|---|---|"]
        for r in e["runs"]:
            L.append(f"| {r['seed']} | {r['planned']} | {r['watch_layer_position']:.2f} | "
                     f"{r['failures_per_episode']:.2f} |")
        L.append("")
    L += ["## Learning: failures per episode", "",
          "product_a with C1 at 60-80 % (003 Fig. 4c), other CoFs as Table 3A.", "",
          f"Robot failures per episode, mean of {args.seeds} seeds.", "",
          "| mode | episodes 1-5 | first fifth | last fifth |", "|---|---|---|---|"]
    for label, r in learn.items():
        if isinstance(r, dict):
            L.append(f"| {label} | {r['first_5']:.2f} | {r['first_fifth']:.2f} | {r['last_fifth']:.2f} |")
    L += ["", f"Expected failures per product when the robot attempts every part: {learn['expected_pure_robotic']:.2f}. "
          "The evaluator's hidden CoF belongs to the part, not to the order or direction, so in pure robotic DSP "
          "(003's setting) the failure count per product cannot fall with learning; what the planner learns there is "
          "the order (above). In the HRC cell the learned failure rates let the planner hand a part that keeps "
          "failing to the human, and failures per episode fall.", "", "![failures](failures.png)", ""]
    (out_dir / "report.md").write_text("\n".join(L))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "logs" / "bench_fdsp")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--latency-episodes", type=int, default=40)
    args = ap.parse_args()
    if args.episodes < 5 or args.seeds < 1 or args.latency_episodes < 1:
        print("error: --episodes must be >= 5, --seeds and --latency-episodes >= 1", file=sys.stderr)
        sys.exit(2)
    from rich.progress import Progress

    args.out.mkdir(parents=True, exist_ok=True)
    with Progress(transient=True) as bar:
        job = bar.add_task("fdsp bench", total=3)
        lat = bench_latency(args.latency_episodes)
        bar.advance(job)
        ex = bench_examples(args.episodes, args.seeds)
        bar.advance(job)
        learn = bench_learning(args.episodes, args.seeds, args.out)
        bar.advance(job)
    (args.out / "bench_fdsp.json").write_text(json.dumps({"latency": lat, "examples": ex, "learning": learn},
                                                         indent=2))
    report(args.out, lat, ex, learn, args)
    for name, r in lat.items():
        print(f"{name}: re-plan median {r['replan_ms_median']:.3f} ms (p95 {r['replan_ms_p95']:.3f}), "
              f"{r['ratio_to_greedy']:.1f}x greedy-v1")
    for k, e in ex.items():
        print(f"example {k}: watched {','.join(e['watch'])} layer position {e['watch_layer_position_mean']:.2f}")
    for label, r in learn.items():
        if isinstance(r, dict):
            print(f"learning [{label}]: failures/episode episodes 1-5 {r['first_5']:.2f}, "
                  f"first fifth {r['first_fifth']:.2f} -> last fifth {r['last_fifth']:.2f}")
    print(f"wrote {args.out / 'report.md'}")


if __name__ == "__main__":
    raise SystemExit(main())
