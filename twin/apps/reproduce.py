"""``twin reproduce``: each paper's reported cases beside ours, one report per paper.

For every case of the four seed papers that the project can run, the report
has one row per reported value: the paper's value, ours, a verdict and why,
and the command that produced ours. Verdicts:

* ``same``: ours equals the paper's value by a stated check -- a sequence or a
  set equal element by element, a relation (e.g. "non-game slower") that
  holds, a flag (e.g. "the task fails") that is present. Every ``same`` row
  carries that check (``Row.check``) so a test can recompute it.
* ``differs``: the value is comparable and ours is not the paper's; ``why``
  says what keeps them apart.
* ``not comparable``: our cell cannot produce the paper's value (a different
  robot or machine, a geometry or normalisation the paper does not give);
  ``why`` says which in one sentence. Never ``same``.

Each report also lists the paper's own inconsistencies, both places cited,
with the reading chosen. Files per paper under ``OUT/<paper>/``:
``report.md``, ``report.html``, ``report.json`` and the pictures (001 Fig.
15-style Gantt charts, Pareto fronts beside the paper's points, 003
confidence curves). ``quick`` shortens the optimisation budgets of 001
Tables 10-12 (the rows say so); every other row is the same in both modes.
"""

from __future__ import annotations

import html
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

SAME, DIFFERS, NC = "same", "differs", "not comparable"
PAPERS = ("000", "001", "002", "003")
TITLES = {
    "000": "Lee et al., Robot-assisted disassembly sequence planning with real-time human motion prediction",
    "001": "Zhou et al., Stackelberg model-based human-robot collaboration in removing screws",
    "002": "Lou et al., Human-robot interactive disassembly planning in Industry 5.0",
    "003": "Ye et al., A self-evolving system for robotic disassembly sequence planning",
}


@dataclass
class Row:
    """One reported value: the paper's, ours, the verdict and why, the command and the check."""

    case: str
    item: str
    paper: str
    ours: str
    verdict: str
    why: str
    command: str
    cite: str
    check: dict[str, Any] | None = None


@dataclass
class Report:
    paper: str
    rows: list[Row] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)
    inconsistencies: list[dict[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        return {v: sum(r.verdict == v for r in self.rows) for v in (SAME, DIFFERS, NC)}

    def to_json(self) -> dict[str, Any]:
        return {"paper": self.paper, "title": TITLES[self.paper], "counts": self.counts(),
                "rows": [asdict(r) for r in self.rows], "figures": [list(f) for f in self.figures],
                "inconsistencies": self.inconsistencies, "notes": self.notes}


# --- checks -----------------------------------------------------------------------------------------------------

def check_passes(check: dict[str, Any]) -> bool:
    """Recompute a row's check: ``sequence`` / ``set`` equality, ``relation`` / ``flag`` truth."""
    kind = check["kind"]
    if kind == "sequence":
        return list(check["paper"]) == list(check["ours"])
    if kind == "set":
        return sorted(check["paper"]) == sorted(check["ours"])
    if kind in ("relation", "flag"):
        return bool(check["ours"]) == bool(check["paper"])
    if kind == "grouped":
        # ``ours`` is a list of groups dispatched at the same instant: any order within a group.
        paper, i = list(check["paper"]), 0
        for g in check["ours"]:
            if sorted(paper[i:i + len(g)]) != sorted(g):
                return False
            i += len(g)
        return i == len(paper)
    if kind == "number":
        return abs(float(check["ours"]) - float(check["paper"])) <= float(check["tol"])
    raise ValueError(f"unknown check kind {kind!r}")


def _seq_row(rep: Report, case: str, item: str, paper: Sequence[str], ours: Sequence[str], why_same: str,
             why_differs: str, command: str, cite: str, kind: str = "sequence") -> Row:
    check = {"kind": kind, "paper": list(paper), "ours": list(ours)}
    ok = check_passes(check)
    if kind == "set":
        shown = lambda xs: ", ".join(sorted(xs, key=_natural))  # noqa: E731
    elif kind == "grouped":
        shown = lambda xs: " ".join(x if isinstance(x, str) else "{" + " ".join(x) + "}" if len(x) > 1  # noqa: E731
                                    else x[0] for x in xs)
    else:
        shown = " ".join
    row = Row(case, item, shown(paper), shown(ours), SAME if ok else DIFFERS, why_same if ok else why_differs,
              command, cite, check if ok else None)
    rep.rows.append(row)
    return row


def _flag_row(rep: Report, case: str, item: str, paper: bool, ours: bool, paper_text: str, ours_text: str,
              why_same: str, why_differs: str, command: str, cite: str, kind: str = "flag") -> Row:
    check = {"kind": kind, "paper": bool(paper), "ours": bool(ours)}
    ok = check_passes(check)
    row = Row(case, item, paper_text, ours_text, SAME if ok else DIFFERS, why_same if ok else why_differs,
              command, cite, check if ok else None)
    rep.rows.append(row)
    return row


def _nc(rep: Report, case: str, item: str, paper: str, ours: str, why: str, command: str, cite: str) -> None:
    rep.rows.append(Row(case, item, paper, ours, NC, why, command, cite))


def _natural(s: str) -> tuple:
    head = s.rstrip("HRC")
    return (int(head), s) if head.isdigit() else (10 ** 6, s)


def _steps(res) -> list[str]:
    """``3R 1H ...`` in start order (ties: the earlier end first)."""
    order = sorted(res.assignments, key=lambda a: (a["start_s"], a["end_s"]))
    return [f"{a['task']}{'R' if a['worker'] == 'robot' else 'H'}" for a in order]


def _groups(res, upto: float | None = None) -> list[list[str]]:
    """Removals grouped by the instant they were dispatched (a group has no order), in time order."""
    out: dict[float, list[str]] = {}
    for a in sorted(res.assignments, key=lambda a: (a["start_s"], a["end_s"])):
        if upto is not None and a["start_s"] > upto + 1e-9:
            continue
        out.setdefault(round(a["start_s"], 6), []).append(f"{a['task']}{'R' if a['worker'] == 'robot' else 'H'}")
    return list(out.values())


def _kind(v) -> str:
    k = getattr(v, "kind", None)
    return str(k if k is not None else v["kind"])


def _vt(v) -> float:
    return float(getattr(v, "t", None) if hasattr(v, "t") else v["t_s"])


# --- pictures ---------------------------------------------------------------------------------------------------

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def gantt_png(res, path: Path, title: str) -> Path:
    """001 Fig. 15 style (the review's chart, ``twin.review.plots.gantt``): one lane per worker, a bar per task
    (moving hatched, removing solid), the separation breaches as red dotted lines."""
    from twin.review.plots import gantt

    bars = [{"task": s.task, "worker": s.worker, "start_s": s.t0, "work_s": s.t1, "end_s": s.t2,
             "outcome": s.outcome} for s in res.segments]
    breaches = [_vt(v) for v in res.violations if _kind(v) == "separation"]
    return gantt(bars, (), (), max((s.t2 for s in res.segments), default=0.0), path, title, breaches=breaches)


# --- 000 --------------------------------------------------------------------------------------------------------

def paper_000(out: Path, quick: bool) -> Report:
    from planner.evaluator import run_planner
    from twin.core.scenario import load

    rep = Report("000")
    cfg = {"horizon": 3, "predictor": "rule-v1"}
    # Case I: toybox.
    toy = load("toybox").product
    res = run_planner(toy, "rhc-v1", config=cfg, record_latency=False)
    steps = _steps(res)
    cmd = "twin plan -s toybox -p rhc-v1 --predictor rule-v1 --horizon 3"
    case = "Case I: toybox, screw 7 unsafe (Sec. V, Fig. 11)"
    _seq_row(rep, case, "screws the robot removes", ["3", "4", "5", "7"],
             [s[:-1] for s in steps if s.endswith("R")], "the set the captions and text state",
             "the re-chosen positions should give the paper's rounds; a different set means the planner or the "
             "toybox numbers changed", cmd, "000 Fig. 11 (a)-(f) captions", kind="set")
    _seq_row(rep, case, "rounds 1-5 (one task a round)", "3R 1H 2H 4R 6H".split(), steps[:5],
             "round by round as the captions: robot 3, human 1, human 2, robot 4, human 6",
             "the positions are chosen (only drawn in Fig. 11); see the toybox file", cmd,
             "000 Fig. 11 (a)-(e) captions, Sec. V Case I")
    _seq_row(rep, case, "rounds 6-7 (reading: the caption)", ["7R", "5R"], steps[5:7],
             "the caption of Fig. 11f: the robot takes screw 7 at round 6, then screw 5",
             "the chosen reading is the caption (see the inconsistencies)", cmd, "000 Fig. 11f caption")
    plans = {r["round"]: [d["task"] + d["worker"][0].upper() for d in r["decision"] + r["preview"]]
             for r in res.rounds}
    for k, paper_plan, cite in ((3, "2H 4R 6H", "Sec. V Case I, round 3"), (4, "4R 5R 6H", "Sec. V Case I, round 4"),
                                (5, "6H 7R 5R", "Sec. V Case I, round 5")):
        _seq_row(rep, case, f"round {k}: three-step optimal sequence", paper_plan.split(), plans.get(k, []),
                 "the N = 3 plan the narrative prints", "our rule-v1 stand-by predictions differ from the "
                 "paper's CNN on camera images, which moves the later steps of the plan", cmd, f"000 {cite}")
    _nc(rep, case, "makespan T", "not reported", f"{res.makespan_s:.1f} s",
        "the paper reports no time for Case I; ours comes from chosen positions and times", cmd, "000 Sec. V")

    # Case II: HDD, modules one at a time.
    hdd = load("hdd").product
    res2 = run_planner(hdd, "rhc-v1", config=cfg, record_latency=False)
    steps2 = _steps(res2)
    cmd2 = "twin plan -s hdd -p rhc-v1 --predictor rule-v1 --horizon 3   # hdd.toml: finish_modules = true"
    case2 = "Case II: HDD, task 2 unsafe, modules one at a time (Sec. V, Table III, Fig. 13)"
    paper_seq = "1H 2R 4H 3H 5R 6H 9H 8R 7H 10R 11H 13H 12R 14H".split()
    _seq_row(rep, case2, "tasks the robot does", ["2", "5", "8", "10", "12"],
             [s[:-1] for s in steps2 if s.endswith("R")], "as the Fig. 13 captions", "see hdd.toml", cmd2,
             "000 Fig. 13 (a)-(n) captions", kind="set")
    _seq_row(rep, case2, "sequence, rounds 1-14", paper_seq, steps2, "round by round as the captions",
             "the positions are chosen (only drawn in Fig. 12-13)", cmd2, "000 Fig. 13 (a)-(n) captions")
    modules: list[str] = []
    for s in steps2:
        m = hdd.task(s[:-1]).module
        if not modules or modules[-1] != m:
            modules.append(m)
    _seq_row(rep, case2, "modules in the order they are worked on (each once)", ["Actuator", "Platter", "Chip"],
             modules, "one module finished before the next (the module rule, planner/modules.py)",
             "the module rule is off or broken", cmd2, "000 Sec. V Case II; Table III")
    plans2 = {r["round"]: [d["task"] + d["worker"][0].upper() for d in r["decision"] + r["preview"]]
              for r in res2.rounds}
    for k, paper_plan in ((3, "4H 5H 3H"), (4, "3H 5H 6H"), (7, "9H 8H 7H"), (8, "8R 7H 10H"),
                          (9, "7H 10R 11H")):
        _seq_row(rep, case2, f"round {k}: three-step optimal sequence", paper_plan.split(), plans2.get(k, []),
                 "the N = 3 plan the narrative prints", "our rule-v1 stand-by predictions differ from the "
                 "paper's CNN (round 5: the paper moved the operator by hand)", cmd2, f"000 Sec. V Case II, round {k}")
    import dataclasses

    off = dataclasses.replace(hdd, cell=dataclasses.replace(hdd.cell, finish_modules=False))
    res3 = run_planner(off, "rhc-v1", config=cfg, record_latency=False)
    rep.notes.append("Without the module rule (finish_modules = false) the same HDD gives "
                     + " ".join(_steps(res3)) + ": the rule, not the numbers alone, keeps the modules apart.")
    # Predictor accuracy.
    acc = json.loads((Path(__file__).resolve().parents[2] / "planner/predictor/cnn_v1.json").read_text())
    _nc(rep, "Human behaviour predictor (Sec. III-B)", "test accuracy of the CNN", "78.4 %",
        f"{100 * acc['test_accuracy']:.1f} % (rule-v1 {100 * acc['rule_v1_test_accuracy']:.1f} %)",
        "ours is measured on the project's own FMU scenes, the paper's on 10 584 camera images of its cell",
        "twin train-predictor   # planner/predictor/cnn_v1.json", "000 Sec. III-B")
    gantt_png(res, out / "toybox_gantt.png", "000 Case I (toybox) / rhc-v1 rule-v1 N=3")
    gantt_png(res2, out / "hdd_gantt.png", "000 Case II (HDD) / rhc-v1 rule-v1 N=3, modules one at a time")
    rep.figures += [("toybox_gantt.png", "Case I timeline (sequential cell)"),
                    ("hdd_gantt.png", "Case II timeline (sequential cell)")]
    rep.inconsistencies.append({
        "what": "Case I rounds 5-6: who removes screw 6, and which screw the robot takes at round 6",
        "place_a": "000 Sec. V Case I, round 5 text and Fig. 11e caption: the human removes screw 6; Fig. 11f "
                   "caption: round 6, the robot is assigned to screw 7",
        "place_b": "000 Sec. V Case I, text after Fig. 11: \"Screw 6 is then chosen and disassembled by the robot\" "
                   "and \"The round is complete after assigning the disassembly of Screw 5 to the robot\"",
        "reading": "the captions: human 6 at round 5, robot 7 at round 6, robot 5 at round 7"})
    rep.inconsistencies.append({
        "what": "Eq. (15) prints the human's effort S^h in the robot's cost",
        "place_a": "000 Eq. (15)", "place_b": "000 Eq. (9) and Table I (S^r: the robot's effort)",
        "reading": "the robot's own effort S^r (planner/rhc.py)"})
    rep.inconsistencies.append({
        "what": "how many sub-assemblies the HDD has",
        "place_a": "000 Sec. V Case II: \"the precedence relationships of the 15 sub-assemblies\"",
        "place_b": "000 Table III and Fig. 13: 14 tasks (component 15 is the base left over)",
        "reading": "14 tasks; the base is not a task"})
    return rep


# --- 001 --------------------------------------------------------------------------------------------------------

TABLE7 = {
    1: ("S2H S3R S4R S1H", 16.7, 0.63, "S2H S4R S3H S1R", None, None, True),
    2: ("S1H S4R S3H S2R", 20.3, 0.71, "S2H S4R S1H S3H", 31.3, 0.76, False),
    3: ("S3H S2R S1H", 18.6, 0.76, "S2H S3H S1H", 28.4, 0.67, False),
    4: ("S2R S3H S1R", 11.0, 0.35, "S1H S2R", None, None, True),
}
TABLE9 = [
    ((0.209, 0.309, 0.336, 0.146), (0.180, 0.230, 0.590), 85.7, 0.527),
    ((0.016, 0.195, 0.787, 0.002), (0.617, 0.031, 0.352), 88.0, 0.495),
    ((0.078, 0.421, 0.404, 0.097), (0.549, 0.146, 0.305), 88.4, 0.47),
    ((0.260, 0.193, 0.524, 0.023), (0.540, 0.103, 0.357), 89.8, 0.466),
    ((0.359, 0.179, 0.430, 0.032), (0.566, 0.054, 0.380), 90.3, 0.451),
    ((0.08, 0.416, 0.341, 0.163), (0.555, 0.082, 0.364), 91.7, 0.443),
    ((0.394, 0.120, 0.371, 0.115), (0.499, 0.198, 0.303), 97.4, 0.442),
]


CASE1_REASON = (
    "Table 5 fixes three relations for case 1 (D_h-S2 < D_h-S1, D_c-S4 < D_c-S3, |S1 S4| = |S2 S3|), and no geometry "
    "keeping them gives both Table 7 processes under the paper's own rules: the Stackelberg cobot preferring S3 to "
    "S4 beside the human's S2 needs |S2 S3| > |S2 S4|; the Stackelberg human, free while the cobot is on S3, may "
    "take neither S1 nor S4, so |S3 S4| <= SR1; the non-game human then picking S3 over S1 needs |S2 S3| < |S2 S1| "
    "and the Stackelberg human picking S1 while the cobot takes S4 needs |S2 S1| <= |S2 S4| -- together a "
    "contradiction (start positions do not help; a search of 62 477 geometries found either process with its "
    "outcome, never both); the shipped geometry keeps the Stackelberg one")


def _until_failure(res) -> tuple[list[list[str]], bool]:
    """The process up to the first separation breach (the paper's "the task fails"), and whether one happened."""
    seps = [_vt(v) for v in res.violations if _kind(v) == "separation"]
    if not seps:
        return _groups(res), False
    return _groups(res, min(seps)), True


def _c(s: str) -> str:
    return s.replace("R", "(C)").replace("H", "(H)")


def _cg(groups: list[list[str]]) -> list[list[str]]:
    return [[_c(x) for x in g] for g in groups]


def paper_001(out: Path, quick: bool) -> Report:
    import numpy as np

    from planner.evaluator import run_planner
    from twin.core.scenario import load

    rep = Report("001")
    geo = ("the paper draws the cases only qualitatively (Table 5), so our coordinates are chosen and T and S "
           "follow from them")
    for k, (st_seq, st_t, st_s, ng_seq, ng_t, ng_s, ng_fails) in TABLE7.items():
        p = load(f"stackelberg_case{k}").product
        case = f"Table 7, case {k}"
        st = run_planner(p, "stackelberg-v1", record_latency=False)
        ng = run_planner(p, "nongame-v1", record_latency=False)
        cmd_s = f"twin plan -s stackelberg_case{k} -p stackelberg-v1"
        cmd_n = f"twin plan -s stackelberg_case{k} -p nongame-v1"
        _seq_row(rep, case, "Stackelberg: disassembly process", [_c(x) for x in st_seq.split()],
                 _cg(_groups(st)), "the process of Table 7 ({...}: dispatched together, any order)",
                 "the chosen case geometry does not give it", cmd_s, "001 Table 7", kind="grouped")
        _nc(rep, case, "Stackelberg: T, S", f"{st_t} s, {st_s}", f"{st.makespan_s:.1f} s, {st.safety_index:.2f}",
            geo, cmd_s, "001 Table 7")
        ng_steps, failed = _until_failure(ng)
        not_found = CASE1_REASON if k == 1 else "the chosen case geometry does not give it"
        _seq_row(rep, case, "non-game: disassembly process" + (" (up to the failure)" if ng_fails else ""),
                 [_c(x) for x in ng_seq.split()], _cg(ng_steps), "the process of Table 7 ({...}: dispatched "
                 "together, any order)", not_found, cmd_n, "001 Table 7", kind="grouped")
        _flag_row(rep, case, "non-game: the cobot enters the human's safety range, the task fails", ng_fails, failed,
                  "fails" if ng_fails else "no failure", "separation breached" if failed else "no breach",
                  "as Table 7", not_found if k == 1 else "Table 7 has the opposite", cmd_n, "001 Table 7")
        if ng_t is not None:
            _flag_row(rep, case, "non-game slower than Stackelberg", ng_t > st_t, ng.makespan_s > st.makespan_s,
                      f"{ng_t} s > {st_t} s", f"{ng.makespan_s:.1f} s vs {st.makespan_s:.1f} s",
                      "the relation Table 7 shows", "the relation is reversed", cmd_n, "001 Table 7, Sec. 5.1.2",
                      kind="relation")
            _nc(rep, case, "non-game: T, S", f"{ng_t} s, {ng_s}", f"{ng.makespan_s:.1f} s, {ng.safety_index:.2f}",
                geo, cmd_n, "001 Table 7")
        if k == 1:
            gantt_png(st, out / "case1_stackelberg_gantt.png", "001 case 1 / stackelberg-v1 (Fig. 15 style)")
            gantt_png(ng, out / "case1_nongame_gantt.png", "001 case 1 / nongame-v1: separation breached")
            rep.figures += [("case1_stackelberg_gantt.png", "case 1, Stackelberg"),
                            ("case1_nongame_gantt.png", "case 1, non-game (red: the failure)")]

    # Table 9 on cover16: the paper's weights in our cell.
    cover = load("cover16").product
    ours9 = []
    for n, (w_h, w_c, t, s) in enumerate(TABLE9, 1):
        # The printed weights are rounded (n.2's w_c sums to 1.001): scaled to sum to 1 (001 Eq. 8, 11).
        weights = {"w_h": [x / sum(w_h) for x in w_h], "w_c": [x / sum(w_c) for x in w_c]}
        res = run_planner(cover, "stackelberg-v1", config={"weights": weights}, record_latency=False)
        ours9.append((res.makespan_s, res.safety_index))
        _nc(rep, "Table 9 (cover16, Table 8 screws)", f"n.{n} weights: T, S", f"{t} s, {s}",
            f"{res.makespan_s:.1f} s, {res.safety_index:.3f}",
            "the paper gives neither the cobot's base nor the start of the hand and the tool relative to the "
            "cover, and the weights act on utilities normalised over those distances",
            "twin plan -s cover16 -p stackelberg-v1   # weights of Table 9 n." + str(n) + " via the planner config",
            "001 Table 9")
    # Tables 10-12: PSO-Pareto, budgets shortened in quick mode.
    from planner.optim.objective import WeightObjective, evaluate_weights, to_simplices
    from planner.optim.pareto import Normaliser, near_optimal
    from planner.optim.pso_pareto import pso_pareto, random_positions

    pop, its, runs = (6, 3, 12) if quick else (30, 20, 200)
    budget_note = f"population {pop}, {its} iterations, {runs} runs each" + (" (--quick)" if quick else "")
    cmd_o = f"twin optimize -s cover16 -p stackelberg-v1 --population {pop} --iterations {its} --runs {runs}"
    with WeightObjective(cover, "stackelberg-v1", seed=0, workers=1) as objective:
        pso = pso_pareto(objective, population=pop, iterations=its, seed=0)
    f = pso.archive.f
    rng = np.random.default_rng(7919)
    keep = near_optimal(f)
    picks = pso.archive.x[keep][rng.integers(int(keep.sum()), size=runs)]

    def episodes(planner_id: str, weights) -> dict[str, float]:
        outs = [evaluate_weights(cover, planner_id, w, 0) for w in weights]
        ok = [o for o in outs if o.feasible] or outs
        t = np.array([o.makespan_s for o in ok])
        s_ = np.array([o.safety_index for o in ok])
        return {"ok": 100.0 * sum(o.feasible for o in outs) / len(outs), "t_min": float(t.min()),
                "t_avg": float(t.mean()), "s_min": float(s_.min()), "s_avg": float(s_.mean())}

    with_ = episodes("stackelberg-v1", picks)
    without = episodes("stackelberg-v1", to_simplices(random_positions(rng, runs)))
    ng_with = episodes("nongame-v1", picks)
    case10 = "Table 10 (cover16): game versus non-game"
    _flag_row(rep, case10, "smallest T: game below non-game", 85.7 < 89.6, with_["t_min"] < ng_with["t_min"],
              "85.7 s < 89.6 s", f"{with_['t_min']:.1f} s vs {ng_with['t_min']:.1f} s",
              "the relation of Table 10 (" + budget_note + ")", "the relation is reversed in our cell ("
              + budget_note + ")", cmd_o, "001 Table 10", kind="relation")
    case11 = "Table 11 (cover16): with / without optimised weights"
    rep.notes.append("Table 11 reading: \"with optimisation\" is the near-optimal part of the Pareto set, the "
                     "solutions Table 9 lists (\"some near-optimal solutions\"): members whose T is within Table "
                     "9's own span of the smallest T (97.4 / 85.7 = 1.137); the long tail of the front, where S "
                     "keeps falling at a large cost in T, is not what the paper runs (its smallest T with "
                     "optimisation, 85.7 s, is Table 9's n.1). planner/optim/pareto.py near_optimal.")
    _flag_row(rep, case11, "average T: with below without", 95.4 < 101.5, with_["t_avg"] < without["t_avg"],
              "95.4 s < 101.5 s", f"{with_['t_avg']:.1f} s vs {without['t_avg']:.1f} s",
              "the relation of Table 11 (" + budget_note + ")", "reversed in our cell (" + budget_note + ")",
              cmd_o, "001 Table 11", kind="relation")
    _flag_row(rep, case11, "proportion of successes: with above without", 100.0 > 62.1, with_["ok"] > without["ok"],
              "100 % > 62.1 %", f"{with_['ok']:.0f} % vs {without['ok']:.0f} %",
              "the relation of Table 11", "not higher with optimised weights in our cell (" + budget_note + ")",
              cmd_o, "001 Table 11", kind="relation")
    _nc(rep, case11, "smallest / average T and S (with)", "85.7 / 95.4 s, 0.41 / 0.47",
        f"{with_['t_min']:.1f} / {with_['t_avg']:.1f} s, {with_['s_min']:.3f} / {with_['s_avg']:.3f}",
        "absolute T and S depend on the start positions and the cobot's base, which the paper does not give",
        cmd_o, "001 Table 11")
    norm = Normaliser.fit(f)
    _nc(rep, "Table 12: population 30", "average HV, running time", "0.38213, 612.6 s",
        f"HV {norm.hv(f):.4f} (T and S min-max normalised over our own front, reference (1.1, 1.1)), "
        f"{pso.elapsed_s:.1f} s at population {pop}",
        "the paper does not state its normalisation of T and S nor its reference point, and times are of another "
        "machine", cmd_o, "001 Table 12, Sec. 5.2.2.3")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    order = np.argsort(f[:, 0])
    ax.plot(f[order, 0], f[order, 1], "o-", c="tab:red", ms=4, label="ours: PSO-Pareto front (" + budget_note + ")")
    ax.scatter(f[keep, 0], f[keep, 1], s=60, facecolors="none", edgecolors="tab:red", label="near-optimal (Table 11 reading)")
    t9 = np.array([(t, s) for _, _, t, s in TABLE9])
    ax.plot(t9[:, 0], t9[:, 1], "s--", c="k", mfc="none", label="001 Table 9 (paper)")
    o9 = np.array(ours9)
    ax.scatter(o9[:, 0], o9[:, 1], marker="x", c="tab:blue", label="Table 9 weights in our cell")
    ax.set_xlabel("T [s]")
    ax.set_ylabel("S (001 Eq. 12)")
    ax.set_title("cover16: fronts beside the paper's points", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "cover16_front.png", dpi=100)
    plt.close(fig)
    rep.figures.append(("cover16_front.png", "001 Table 9 points beside our Pareto front"))
    # Table 14 keyboard.
    kb = load("keyboard13").product
    res = run_planner(kb, "stackelberg-v1", record_latency=False)
    gantt_png(res, out / "keyboard_gantt.png", "001 keyboard (Table 14) / stackelberg-v1, Table 9 n.1 weights")
    rep.figures.append(("keyboard_gantt.png", "001 Fig. 15 style Gantt chart of the keyboard"))
    robot = sorted((a["task"] for a in res.assignments if a["worker"] == "robot"), key=_natural)
    _nc(rep, "Table 14 / Fig. 15: keyboard", "Gantt chart of the optimal solution", "drawn only (Fig. 15)",
        f"T {res.makespan_s:.1f} s, S {res.safety_index:.2f}, cobot: {', '.join(robot) or 'none'}",
        "Fig. 15 gives no numbers, and the weights the paper optimised for the keyboard are not printed",
        "twin plan -s keyboard13 -p stackelberg-v1", "001 Table 14, Fig. 15")
    rep.inconsistencies.append({
        "what": "which cases fail under the non-game approach",
        "place_a": "001 Sec. 5.1.2 text: \"In Case 1 and Case 3, results generated by the non-game approach are "
                   "failed to ensure the safety requirement\"",
        "place_b": "001 Table 7: cases 1 and 4 fail; case 3 has T 28.4 s, S 0.67 and the text on case 3 says \"the "
                   "safety requirements of both the approaches are satisfactory\"",
        "reading": "Table 7: cases 1 and 4 fail"})
    rep.inconsistencies.append({
        "what": "the order Table 7 lists two removals that start together",
        "place_a": "001 Table 7 case 4, Stackelberg: S2(C) -> S3(H), the cobot's running S2 first",
        "place_b": "001 Table 7 case 4, non-game: S1(H) -> S2(C), the same running S2 after the human's step",
        "reading": "removals dispatched at the same instant form a group with no order ({...} in the rows)"})
    rep.inconsistencies.append({
        "what": "case 1 distance relation",
        "place_a": "001 Table 5 case 1: D_{c-S4} < D_{h-S3} (cobot to S4 against human to S3)",
        "place_b": "001 Table 5 describes each case by one worker's distances (case 2: D_{h-S2} = D_{h-S1})",
        "reading": "both kept: the chosen geometry has D_{c-S4} < D_{c-S3} and D_{h-S2} < D_{h-S1}"})
    return rep


# --- 002 --------------------------------------------------------------------------------------------------------

def paper_002(out: Path, quick: bool) -> Report:
    from planner.mohgwo.front import solve
    from planner.mohgwo.pick import pick
    from twin.apps.front import front_png
    from twin.core.scenario import load

    rep = Report("002")
    product = load("control_box").product
    paper_plan = "1R 2H 4R 10H 12H 13H".split()
    case = "Sec. IV: the plan the experts choose (control box, Table III)"
    for seed in (0, 1, 2):
        front = solve(product, {"seed": seed, "selective": True})
        objs = [m.objectives for m in front.members]
        k, rule = pick(objs)
        chosen = [s for s in front.members[k].label().split("-")]
        _seq_row(rep, case, f"default pick ({rule}), seed {seed}", paper_plan, chosen,
                 "the expert's benefit-cost trade-off f1 / f2 picks the paper's plan (planner/mohgwo/pick.py)",
                 "the chosen values and ratings of control_box.toml do not make it the trade-off",
                 f"twin plan -s control_box -p mohgwo-v1 --seed {seed}", "002 Sec. IV")
        kp, _ = pick(objs, "-".join(paper_plan), plans=[m.sequence for m in front.members])
        if seed == 0:
            front_png(front.members, k, out / "control_box_front.png",
                      "control_box / mohgwo-v1 / seed 0: selective front, the paper's plan ringed")
            rep.figures.append(("control_box_front.png", "002 selective Pareto front (the paper prints no front)"))
            first = front.members[k]
        rep.notes.append(f"seed {seed}: the paper's plan is K = {kp} of {len(front.members)} "
                         f"(`--pick {'-'.join(paper_plan)}` names it at every seed)")
    _nc(rep, "Sec. IV: objectives of the chosen plan", "profit f1, cost f2, time f3", "not reported",
        f"{first.profit:.1f}, {first.cost:.2f}, {first.time:.1f} s",
        "the paper gives no values, complexity or strain ratings, so ours are chosen",
        "twin plan -s control_box -p mohgwo-v1", "002 Sec. IV, Tables I-II")
    rep.inconsistencies.append({
        "what": "what task 9 is",
        "place_a": "002 Table III: task 9 \"Recycle camera\", task 10 \"Remove the Raspberry Pi cover\"",
        "place_b": "002 Sec. IV: \"task 9 (disassemble the cover and fan of the Raspberry Pi by the operator)\"",
        "reading": "task 10: the next step, 12 \"Remove camera after Raspberry Pi cover\", needs the cover off"})
    return rep


# --- 003 --------------------------------------------------------------------------------------------------------

TABLE4_73 = "F3 F4 F2 C5 C4 C3 F1 C1 C2".split()
TABLE6 = "F4 F1 C2 C1 F3 F2 C3 C5 C4".split()
TABLE7E = "E1 E2 H1 A1 A2 F B H2 C1 H3 C2 H4 D H5 G".split()
TABLE8D = "H1 A1 A2 E2 E1 B H2 F C1 H3 C2 H4 D H5 G".split()
TABLE9E = "N1 N3 N2 B4 B7 B5 B6 W3 W6 W4 B3 B1 B2 W2 W5 W1 C4 C3 C1 S2 C2 S1".split()


def paper_003(out: Path, quick: bool) -> Report:
    import numpy as np

    from planner.fdsp import evolve, with_chance_of_failure
    from twin.core.scenario import load

    rep = Report("003")
    episodes = 100  # 003 Table 4: 100 cycles
    a = load("product_a").product
    top = {"F4", "F1", "C2", "C1"}
    cases = [
        ("Example 1a (Table 3A, Table 4)", a, {}, TABLE4_73, "twin evolve -s product_a --episodes 100",
         "003 Table 4, cycle 73", "bottom half first (Sec. 5.2)", False),
        ("Example 1b (Table 5A, Table 6)", a, {"F2": (0.12, 0.2), "F3": (0.12, 0.2), "F1": (0.08, 0.12)}, TABLE6,
         "twin evolve -s product_a --episodes 100 --cof F2=0.12,0.2 --cof F3=0.12,0.2 --cof F1=0.08,0.12",
         "003 Table 6", "top half first (Sec. 6.1.1)", True),
    ]
    b = load("product_b").product
    cases += [("Example 2a (Table 7)", b, {}, TABLE7E, "twin evolve -s product_b --episodes 100", "003 Table 7E",
               None, None),
              ("Example 2b (Table 8)", b, {t: (0.16, 0.4) for t in ("E1", "E2", "F")}, TABLE8D,
               "twin evolve -s product_b --episodes 100 --cof E1=0.16,0.4 --cof E2=0.16,0.4 --cof F=0.16,0.4",
               "003 Table 8D", None, None),
              ("Example 3 (Table 9)", load("product_c").product, {}, TABLE9E, "twin evolve -s product_c --episodes 100",
               "003 Table 9E", None, None)]
    impossible = ("The paper's own numbers rule out a sequence check: Fig. 1 and the contact matrix (Table 2) are not "
                  "in the text, so our product A geometry is chosen; the recommended sequence is one sample of a "
                  "stochastic run (\"no run is the same\", Sec. 6.1.1; Table 4 itself shows three different DSPs "
                  "in one 100-cycle run), and its steady-state matrices (Tables 3, 5) disagree with its own "
                  "layered set, e.g. C4, alone in the last layer, leaves fifth in Table 4 before C3 and F1 of "
                  "earlier layers, so no single geometry and layer rule can be fitted to both tables.")
    conf_track = []
    replan: dict[int, float] = {}
    for name, product, cof, paper_seq, cmd, cite, half_claim, top_first in cases:
        p = with_chance_of_failure(product, cof) if cof else product
        planner, records = evolve(p, episodes, 0, {})
        rec = planner.recommended()
        ours = [t for t, _ in rec["mode"]["sequence"]]
        layered = product.name != "product_a"
        layers = [[m_id for m_id in (planner.model.ids[i] for i in layer)] for layer in planner.model.layers]
        if layered:
            by_layer = [[t for t in ours if t in set(layer)] for layer in layers]
            _seq_row(rep, name, "recommended DSP, layer by layer (003 Sec. 4.1: order within a layer is "
                     "interchangeable)", paper_seq, by_layer, "every layer's components in the table's places",
                     "a component leaves in another layer than the table's", cmd, cite, kind="grouped")
            _seq_row(rep, name, "recommended DSP, exact order", paper_seq, ours, "component order as the table",
                     "within a layer the order is interchangeable (Sec. 4.1) and set by the noise of the run "
                     "(\"no run is the same\", Sec. 6.1.1); our contact description of Fig. 6 is a reading",
                     cmd, cite)
        else:
            rep.rows.append(Row(name, "recommended DSP (the mode sequence)", " ".join(paper_seq), " ".join(ours),
                                NC, impossible, cmd, cite))
            k = 4
            first = set(ours[:k])
            claim = (first == top) if top_first else (len(first & top) <= 1)
            _flag_row(rep, name, half_claim + ", strict layers (default)", True, claim, half_claim,
                      "first four: " + " ".join(ours[:k]), "the half the paper says comes first does",
                      "strict layers remove every fastener first, so no half can come first",
                      cmd, cite.replace("Table 4, cycle 73", "Sec. 5.2"))
            cross, _ = evolve(p, episodes, 0, {"strict_layers": False, "layer_weight": 0.0})
            xs = [t for t, _ in cross.recommended()["mode"]["sequence"]]
            first = set(xs[:k])
            claim = (first == top) if top_first else (len(first & top) <= 1)
            _flag_row(rep, name, half_claim + ", layers crossed (the reading of Tables 4 and 6)", True, claim,
                      half_claim, "first four: " + " ".join(xs[:k]), "the half the paper says comes first does",
                      "with our chosen geometry the learned matrices do not favour that half", cmd + " --layer-weight 0",
                      cite.replace("Table 4, cycle 73", "Sec. 5.2"))
        if product.name == "product_a" and not cof:
            m = planner.model
            i = m.ids.index("C1")
            d = min(range(len(m.directions)), key=lambda j: str(m.directions[j]) != "x-")
            conf_track.append(("C1 x- (1a)", [r["confidence"][i][d] for r in records]))
            i = m.ids.index("F1")
            conf_track.append(("F1 (1a), first direction", [r["confidence"][i][0] for r in records]))
        lat = [x for r in records for x in r["replan_ms"]]
        rep.notes.append(f"{name}: {len(product.tasks)} parts, re-plan {np.mean(lat):.3f} ms mean")
        replan[len(product.tasks)] = float(np.mean(lat))
    # Table 10: re-plan time against part count.
    _nc(rep, "Table 10: re-planning time", "FDSPA time per re-plan", "19-184 ms (9 to 22 parts)",
        ", ".join(f"{n} parts {ms:.2f} ms" for n, ms in sorted(replan.items())) + " (mean per decision)",
        "another machine (i7-7700, Windows) and another implementation; only the trend with part count compares",
        "twin evolve -s product_a|product_b|product_c --episodes 100", "003 Table 10")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    for label, ys in conf_track:
        ax.plot(range(1, len(ys) + 1), ys, label=label)
    ax.set_xlabel("cycle")
    ax.set_ylabel("confidence U")
    ax.set_title("003 Fig. 4-5 style: confidence over the cycles (product A, 1a)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "confidence.png", dpi=100)
    plt.close(fig)
    rep.figures.append(("confidence.png", "003 Figs. 4-5 style confidence curves"))
    rep.inconsistencies.append({
        "what": "whether layers may be crossed",
        "place_a": "003 Sec. 4.1: \"different layers cannot be swappable\"",
        "place_b": "003 Table 4 (cycle 73: C5 and C4 before F1) and Table 6 (C2, C1 before F3, F2) cross the "
                   "layers {F1..F4 | C1, C2, C3, C5 | C4} of Sec. 5.2; Tables 7-9 keep them",
        "reading": "strict layers (fdsp-v1 default, which Tables 7-9 keep); strict_layers = false lets a later "
                   "layer go first at layer_weight per layer, the reading of Tables 4 and 6"})
    rep.inconsistencies.append({
        "what": "which direction Fig. 5 plots",
        "place_a": "003 Sec. 4.6: \"the confidence values of component F1 along the Y-direction\"",
        "place_b": "003 Fig. 5 caption: \"F1 along the X- direction\"", "reading": "reported as drawn, not checked"})
    return rep


RUNNERS: dict[str, Callable[[Path, bool], Report]] = {"000": paper_000, "001": paper_001, "002": paper_002,
                                                        "003": paper_003}


# --- writers ----------------------------------------------------------------------------------------------------

def _md_cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def write_markdown(rep: Report, path: Path) -> None:
    c = rep.counts()
    lines = [f"# {rep.paper}: {TITLES[rep.paper]}", "",
             f"same {c[SAME]} / differs {c[DIFFERS]} / not comparable {c[NC]}", ""]
    case = None
    for r in rep.rows:
        if r.case != case:
            case = r.case
            lines += ["", f"## {case}", "", "| item | paper | ours | verdict | why | command | cited |",
                      "|---|---|---|---|---|---|---|"]
        lines.append("| " + " | ".join(_md_cell(x) for x in (r.item, r.paper, r.ours, f"**{r.verdict}**", r.why,
                                                               f"`{r.command}`", r.cite)) + " |")
    if rep.figures:
        lines += ["", "## Pictures", ""] + [f"![{cap}]({fn})\n\n{cap}\n" for fn, cap in rep.figures]
    if rep.inconsistencies:
        lines += ["", "## The paper's own inconsistencies", ""]
        for i in rep.inconsistencies:
            lines += [f"- **{i['what']}**: {i['place_a']}; but {i['place_b']}. Reading chosen: {i['reading']}."]
    if rep.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in rep.notes]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_html(rep: Report, path: Path) -> None:
    e = html.escape
    c = rep.counts()
    colour = {SAME: "#d8f0d8", DIFFERS: "#f8d8d8", NC: "#eeeeee"}
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{e(rep.paper)} reproduced</title>",
             "<style>body{font-family:sans-serif;max-width:1200px;margin:1em auto}table{border-collapse:collapse;"
             "width:100%}td,th{border:1px solid #bbb;padding:3px 6px;font-size:13px;vertical-align:top}"
             "code{font-size:12px}</style></head><body>",
             f"<h1>{e(rep.paper)}: {e(TITLES[rep.paper])}</h1>",
             f"<p>same {c[SAME]} / differs {c[DIFFERS]} / not comparable {c[NC]}</p>"]
    case = None
    for r in rep.rows:
        if r.case != case:
            if case is not None:
                parts.append("</table>")
            case = r.case
            parts.append(f"<h2>{e(case)}</h2><table><tr><th>item</th><th>paper</th><th>ours</th><th>verdict</th>"
                         "<th>why</th><th>command</th><th>cited</th></tr>")
        parts.append(f"<tr style='background:{colour[r.verdict]}'><td>{e(r.item)}</td><td>{e(r.paper)}</td>"
                     f"<td>{e(r.ours)}</td><td><b>{e(r.verdict)}</b></td><td>{e(r.why)}</td>"
                     f"<td><code>{e(r.command)}</code></td><td>{e(r.cite)}</td></tr>")
    if case is not None:
        parts.append("</table>")
    for fn, cap in rep.figures:
        parts.append(f"<figure><img src='{e(fn)}' style='max-width:100%'><figcaption>{e(cap)}</figcaption></figure>")
    if rep.inconsistencies:
        parts.append("<h2>The paper's own inconsistencies</h2><ul>")
        for i in rep.inconsistencies:
            parts.append(f"<li><b>{e(i['what'])}</b>: {e(i['place_a'])}; but {e(i['place_b'])}. "
                         f"Reading chosen: {e(i['reading'])}.</li>")
        parts.append("</ul>")
    if rep.notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{e(n)}</li>" for n in rep.notes) + "</ul>")
    parts.append("</body></html>")
    path.write_text("\n".join(parts), encoding="utf-8")


def reproduce(papers: Sequence[str], out: Path, quick: bool = False,
              on_paper: Callable[[str], None] | None = None) -> dict[str, Report]:
    """Run each paper's cases and write ``out/<paper>/report.{md,html,json}`` and its pictures."""
    reports: dict[str, Report] = {}
    for paper in papers:
        d = Path(out) / paper
        d.mkdir(parents=True, exist_ok=True)
        if on_paper:
            on_paper(paper)
        rep = RUNNERS[paper](d, quick)
        for r in rep.rows:
            if r.verdict == SAME and (r.check is None or not check_passes(r.check)):
                raise AssertionError(f"{paper}: row {r.case} / {r.item} is 'same' without a passing check")
        write_markdown(rep, d / "report.md")
        write_html(rep, d / "report.html")
        (d / "report.json").write_text(json.dumps(rep.to_json(), indent=1, default=str) + "\n", encoding="utf-8")
        reports[paper] = rep
    return reports
