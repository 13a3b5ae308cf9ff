"""``twin reproduce --quick``: reports written, every "same" row checked against the paper value it cites."""

from __future__ import annotations

import json

import pytest

from twin.apps.reproduce import DIFFERS, NC, SAME, check_passes
from twin.cli import main

# The paper values the acceptance rows must meet, copied here from the papers (not from twin/apps/reproduce.py).
PAPER = {
    ("000", "screws the robot removes"): ["3", "4", "5", "7"],                               # 000 Fig. 11
    ("000", "rounds 1-5 (one task a round)"): "3R 1H 2H 4R 6H".split(),                       # 000 Fig. 11
    ("000", "tasks the robot does"): ["2", "5", "8", "10", "12"],                             # 000 Fig. 13
    ("000", "sequence, rounds 1-14"): "1H 2R 4H 3H 5R 6H 9H 8R 7H 10R 11H 13H 12R 14H".split(),
    ("000", "modules in the order they are worked on (each once)"): ["Actuator", "Platter", "Chip"],
    ("002", "default pick (expert), seed 0"): "1R 2H 4R 10H 12H 13H".split(),                 # 002 Sec. IV
    ("002", "default pick (expert), seed 1"): "1R 2H 4R 10H 12H 13H".split(),
    ("002", "default pick (expert), seed 2"): "1R 2H 4R 10H 12H 13H".split(),
}
TABLE7 = {  # 001 Table 7, (Stackelberg, non-game) processes
    1: ("S2(H) S3(C) S4(C) S1(H)", "S2(H) S4(C) S3(H) S1(C)"),
    2: ("S1(H) S4(C) S3(H) S2(C)", "S2(H) S4(C) S1(H) S3(H)"),
    3: ("S3(H) S2(C) S1(H)", "S2(H) S3(H) S1(H)"),
    4: ("S2(C) S3(H) S1(C)", "S1(H) S2(C)"),
}
# Rows that are "same" today; a regression shows as a lower count.
SAME_COUNT = {"000": 11, "001": 15, "002": 3, "003": 4}


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    return out, {p: json.loads((out / p / "report.json").read_text()) for p in ("000", "001", "002", "003")}


def test_reports_and_pictures_are_written(reports) -> None:
    out, docs = reports
    for paper, doc in docs.items():
        md = (out / paper / "report.md").read_text()
        html = (out / paper / "report.html").read_text()
        assert md.startswith(f"# {paper}:") and "<table>" in html and "inconsistencies" in md
        assert doc["inconsistencies"], paper
        for fn, _ in doc["figures"]:
            assert (out / paper / fn).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", (paper, fn)
            assert fn in md and fn in html
        for r in doc["rows"]:
            assert r["verdict"] in (SAME, DIFFERS, NC) and r["why"] and r["command"] and r["cite"], r
    pictures = {p: [fn for fn, _ in d["figures"]] for p, d in docs.items()}
    assert "keyboard_gantt.png" in pictures["001"] and "cover16_front.png" in pictures["001"]
    assert "confidence.png" in pictures["003"]


def test_every_same_row_passes_its_check_against_the_paper(reports) -> None:
    _, docs = reports
    for paper, doc in docs.items():
        for r in doc["rows"]:
            if r["verdict"] != SAME:
                continue
            assert r["check"] is not None and check_passes(r["check"]), r
            want = PAPER.get((paper, r["item"]))
            if want is not None:
                assert r["check"]["paper"] == want, r
        assert doc["counts"][SAME] == sum(r["verdict"] == SAME for r in doc["rows"])
    assert {p: d["counts"][SAME] for p, d in docs.items()} == SAME_COUNT


def test_done_when_rows(reports) -> None:
    """The issue's acceptance rows: 000 robot tasks and modules, 001 Table 7, 002 the paper's plan."""
    _, docs = reports
    same = {(p, r["case"], r["item"]) for p, d in docs.items() for r in d["rows"] if r["verdict"] == SAME}
    for item in ("screws the robot removes", "tasks the robot does",
                 "modules in the order they are worked on (each once)"):
        assert any(p == "000" and i == item for p, _, i in same), item
    for seed in (0, 1, 2):
        assert ("002", "Sec. IV: the plan the experts choose (control box, Table III)",
                f"default pick (expert), seed {seed}") in same
    rows = {(r["case"], r["item"]): r for r in docs["001"]["rows"]}
    for k, (st, ng) in TABLE7.items():
        st_row = rows[(f"Table 7, case {k}", "Stackelberg: disassembly process")]
        assert st_row["paper"] == st and st_row["verdict"] == SAME
        ng_item = "non-game: disassembly process" + (" (up to the failure)" if k in (1, 4) else "")
        assert rows[(f"Table 7, case {k}", ng_item)]["paper"] == ng
    for k in (1, 4):  # 001 Table 7: the non-game task fails in cases 1 and 4
        r = rows[(f"Table 7, case {k}", "non-game: the cobot enters the human's safety range, the task fails")]
        assert r["paper"] == "fails"


def test_bad_paper_is_one_line_exit_2(tmp_path, capsys) -> None:
    assert main(["reproduce", "--paper", "004", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--paper" in err[0]


def test_gantt_of_an_evaluator_result_is_the_reviews_chart(tmp_path, monkeypatch) -> None:
    """twin reproduce draws its Gantt charts with the review's renderer: moving hatched, then removing."""
    from planner.evaluator import run_planner
    from twin.apps import reproduce
    from twin.core.scenario import load
    from twin.review import plots

    res = run_planner(load("stackelberg_case1").product, "nongame-v1", record_latency=False)
    drawn = []
    monkeypatch.setattr(plots, "gantt", lambda bars, *a, **k: drawn.append((bars, a, k)) or a[3])
    assert reproduce.gantt_png(res, tmp_path / "g.png", "case 1") == tmp_path / "g.png"
    ((bars, (rounds, stops, end_s, _path, title), kw),) = drawn
    assert [(b["task"], b["start_s"], b["work_s"], b["end_s"]) for b in bars] == [
        (s.task, s.t0, s.t1, s.t2) for s in res.segments]
    assert rounds == () and stops == () and end_s == max(s.t2 for s in res.segments) and title == "case 1"
    assert kw["breaches"] == [reproduce._vt(v) for v in res.violations if reproduce._kind(v) == "separation"]
    monkeypatch.undo()
    png = plots.gantt(bars, (), (), end_s, tmp_path / "b.png", "case 1", breaches=[1.0])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
