"""`twin review`, `twin compare`, `twin view` on real co-simulated runs.

Two runs are made once per module with the real twin (MuJoCo cell, human
FMU, CAN screwdriver): the shipped toybox to the end, and a toybox variant
whose robot-only screw 7 is rusted while the cobot is allowed to try it, run
in parallel mode so that the hand and the tool meet (protective stop) and the
robot fails on the torque limit (failure, re-plan, an attempt still running
when the run is cut at 80 s).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import html.parser
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
PNGS = ("gantt.png", "distances.png", "body_parts.png", "topview.png", "can.png")


# The installed console script, as a user runs it (`python -m twin.cli` imports the CLI module twice).
TWIN = Path(sys.executable).with_name("twin")


def twin(*args: str, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    # A wide virtual terminal, so rich tables are not squeezed the way an 80-column pipe would squeeze them.
    env = {**(env if env is not None else os.environ), "COLUMNS": "200"}
    return subprocess.run([str(TWIN), *args], capture_output=True, text=True, cwd=ROOT, timeout=timeout, env=env)


def one_error_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    return lines[0]


def summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("review-runs")
    text = (ROOT / "twin/scenarios/toybox.toml").read_text()
    text = text.replace('name = "toybox"', 'name = "toybox_rusted"', 1)
    # A quick hand (1 m/s): its share of the stop distance (v_h (T_r + T_s), twin/core/components/safety.py) exceeds the range
    # the planner keeps, so the tool is stopped while the two work side by side.
    text = text.replace('[cell]\n', '[cell]\ncobot_may_remove_rusted = true\nhand_speed = 1.0\n', 1)
    text = text.replace("hazardous = true", 'condition = "rusted"\nhazardous = true', 1)
    rusted = base / "toybox_rusted.toml"
    rusted.write_text(text)
    out = {"done": base / "toybox", "failed": base / "rusted"}
    r = twin("run", "--scenario", "toybox", "--planner", "greedy-v1", "--out", str(out["done"]), "--quiet")
    assert r.returncode == 0, r.stderr
    r = twin("run", "--scenario", str(rusted), "--planner", "greedy-v1", "--mode", "parallel", "--out",
             str(out["failed"]), "--quiet", "--no-rerun", "--max-sim-time", "80", "--failure-cap", "50")
    # The cobot keeps failing the rusted hazardous screw nobody else may do until the 80 s cut: exit 3.
    assert r.returncode == 3 and "unfinished: max_sim_time" in r.stderr, r.stderr
    s = summary(out["failed"])
    assert s["tasks_failed"] >= 1 and s["protective_stops"] >= 1, "the crafted run no longer fails or stops"
    assert summary(out["done"])["finished"]
    return out


class _Report(html.parser.HTMLParser):
    """Collects the KPI cells (data-key/data-value) and the rows of the Gantt data table."""

    def __init__(self) -> None:
        super().__init__()
        self.kpis: dict[str, object] = {}
        self.gantt_rows: list[list[str]] = []
        self.gantt_classes: list[str] = []
        self.images: list[str] = []
        self._in_gantt = False
        self._row: list[str] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "data-key" in a:
            self.kpis[a["data-key"]] = json.loads(a["data-value"])
        if tag == "table" and a.get("id") == "gantt-data":
            self._in_gantt = True
        if self._in_gantt and tag == "tr":
            self._row = []
            self.gantt_classes.append(a.get("class") or "")
        if self._row is not None and tag == "td":
            self._cell = []
        if tag == "img":
            self.images.append(a.get("src", ""))

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        if tag == "tr" and self._row is not None:
            if self._row:
                self.gantt_rows.append(self._row)
            else:
                self.gantt_classes.pop()
            self._row = None
        if tag == "table":
            self._in_gantt = False

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def parse(path: Path) -> _Report:
    p = _Report()
    p.feed(path.read_text(encoding="utf-8"))
    return p


@pytest.mark.parametrize("which", ["done", "failed"])
def test_report_numbers_equal_summary(runs, which) -> None:
    run = runs[which]
    r = twin("review", str(run))
    assert r.returncode == 0, r.stderr
    assert "report.html" in r.stdout
    report = run / "review" / "report.html"
    rep = parse(report)
    s = summary(run)
    assert set(s) <= set(rep.kpis), set(s) - set(rep.kpis)
    for key, value in s.items():
        assert rep.kpis[key] == value, key
    for name in PNGS:
        png = run / "review" / name
        assert png.is_file() and png.stat().st_size > 2000, name
        from PIL import Image

        with Image.open(png) as im:
            assert im.size[0] > 300 and im.size[1] > 150
    # Self-contained: every figure is embedded.
    assert len(rep.images) == len(PNGS) and all(src.startswith("data:image/png;base64,") for src in rep.images)
    assert f"{s['makespan_s']:.3f}" in report.read_text()


def test_review_needs_only_the_mcap(runs, tmp_path) -> None:
    """A folder with nothing but run.mcap gives the same numbers: summary.json is never read."""
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(runs["failed"] / "run.mcap", alone / "run.mcap")
    r = twin("review", str(alone / "run.mcap"))
    assert r.returncode == 0, r.stderr
    rep = parse(alone / "review" / "report.html")
    for key, value in summary(runs["failed"]).items():
        assert rep.kpis[key] == value, key


def test_failure_protective_stop_and_replan_in_the_report(runs) -> None:
    from twin.review.report import build, round_rows

    review = build(runs["failed"], runs["failed"] / "review-lib")
    s = summary(runs["failed"])
    failed = [b for b in review.gantt if b["outcome"] == "failed"]
    assert len(failed) == s["tasks_failed"] >= 1
    assert all(b["task"] == "7" and b["worker"] == "robot" and b["reason"] == "torque_limit" for b in failed)
    assert [b["end_s"] for b in failed] == [a["end_s"] for a in s["assignments"] if a["outcome"] == "failed"]
    # The attempt the 80 s cut interrupted is drawn as running, not as done.
    assert review.gantt[-1]["outcome"] == "running"
    rows = round_rows(review.log)
    assert any(r["replan"] for r in rows)
    assert [r["replan"] for r in rows].index(True) > 0
    # The HTML's Gantt data marks exactly the failed attempts.
    rep = parse(review.html)
    marked = [row for row, cls in zip(rep.gantt_rows, rep.gantt_classes, strict=True) if cls == "fail"]
    assert len(marked) == len(failed) and all("torque_limit" in " ".join(row) for row in marked)
    # Stops are recomputed from the on/off events to the step.
    assert review.kpis.values["time_in_stop_s"] == s["time_in_stop_s"] > 0


def _truncate(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


def test_truncated_foreign_and_missing_logs_exit_2(runs, tmp_path) -> None:
    from twin.review.log import ReviewError, read_run

    mcap = runs["done"] / "run.mcap"
    cut = _truncate(mcap, tmp_path / "cut.mcap", 0.5)
    line = one_error_line(twin("review", str(cut)))
    assert "truncated" in line and "cut.mcap" in line
    assert not (tmp_path / "review").exists()  # nothing written next to a bad log
    for frac in (0.02, 0.999):  # inside the header / just short of the footer
        with pytest.raises(ReviewError, match="truncated"):
            read_run(_truncate(mcap, tmp_path / f"cut{frac}.mcap", frac))
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes((runs["done"] / "summary.json").read_bytes())
    line = one_error_line(twin("review", str(foreign)))
    assert "not an MCAP file" in line and "foreign.mcap" in line
    # A valid MCAP that is not one of ours.
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/imu", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    with pytest.raises(ReviewError, match="not an hrc-twin run log.*/events"):
        read_run(other)
    line = one_error_line(twin("review", str(tmp_path)))
    assert "no run.mcap" in line and str(tmp_path) in line
    with pytest.raises(ReviewError, match="no such file"):
        read_run(tmp_path / "nope")


def test_notes_sidecar_report_and_compare(runs, tmp_path) -> None:
    run = tmp_path / "noted"
    shutil.copytree(runs["done"], run)
    digest = hashlib.sha256((run / "run.mcap").read_bytes()).hexdigest()
    r = twin("review", str(run), "--note", "stand-by predictions look right", "--approve", "--by", "alice")
    assert r.returncode == 0, r.stderr
    env = {**os.environ, "USER": "bob"}
    r = twin("review", str(run), "--note", "screw 7 took too long", "--reject", env=env)
    assert r.returncode == 0, r.stderr
    notes = [json.loads(ln) for ln in (run / "review" / "notes.jsonl").read_text().splitlines()]
    assert [(n["by"], n["verdict"], n["note"]) for n in notes] == [
        ("alice", "approve", "stand-by predictions look right"), ("bob", "reject", "screw 7 took too long")]
    for n in notes:
        at = dt.datetime.fromisoformat(n["at"].replace("Z", "+00:00"))
        assert at.utcoffset() == dt.timedelta(0)
        assert abs((dt.datetime.now(dt.UTC) - at).total_seconds()) < 600
    assert hashlib.sha256((run / "run.mcap").read_bytes()).hexdigest() == digest
    page = (run / "review" / "report.html").read_text()
    assert "screw 7 took too long" in page and "rejected" in page and "alice" in page
    r = twin("compare", str(run), str(runs["failed"]), "--out", str(tmp_path / "cmp"))
    assert r.returncode == 0, r.stderr
    import csv

    rows = {row["run"]: row for row in csv.DictReader((tmp_path / "cmp" / "compare.csv").open())}
    assert (rows[run.name]["verdict"], rows[run.name]["notes"]) == ("reject", "2")
    assert rows[runs["failed"].name]["verdict"] == ""
    assert "screw 7 took too long" in (tmp_path / "cmp" / "compare.html").read_text()
    one_error_line(twin("review", str(run), "--note", "x", "--approve", "--reject"))
    one_error_line(twin("review", str(run), "--approve"))


def test_compare_runs_and_sweep_folder(runs, tmp_path) -> None:
    import csv

    out = tmp_path / "cmp"
    r = twin("compare", str(runs["done"]), str(runs["failed"]), "--out", str(out))
    assert r.returncode == 0, r.stderr
    for name in ("compare.html", "compare.csv", "compare.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 500
    rows = list(csv.DictReader((out / "compare.csv").open()))
    by_run = {row["run"]: row for row in rows}
    for which in ("done", "failed"):
        s = summary(runs[which])
        row = by_run[runs[which].name]
        assert float(row["makespan_s"]) == s["makespan_s"]
        assert float(row["safety_index"]) == s["safety_index"]
        assert float(row["tasks_failed"]) == s["tasks_failed"]
        assert row["source"] == "run.mcap"
    # A sweep folder: episodes with summary.json only (runs written with --no-log).
    sweep = tmp_path / "sweep"
    for i, which in enumerate(("done", "failed", "done")):
        ep = sweep / f"ep{i}"
        ep.mkdir(parents=True)
        shutil.copy(runs[which] / "summary.json", ep / "summary.json")
    r = twin("compare", str(sweep))
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((sweep / "compare" / "compare.csv").open()))
    assert [row["run"] for row in rows] == ["ep0", "ep1", "ep2"]
    assert all(row["source"] == "summary.json" for row in rows)
    assert float(rows[1]["time_in_stop_s"]) == summary(runs["failed"])["time_in_stop_s"]
    assert "means per scenario" in r.stdout  # ep0 and ep2 share scenario, planner and predictor
    line = one_error_line(twin("compare", str(tmp_path / "empty-does-not-exist")))
    assert "no such file" in line
    (tmp_path / "empty").mkdir()
    assert "no run folders" in one_error_line(twin("compare", str(tmp_path / "empty")))


def test_view_prints_commands_without_a_display(runs) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = twin("view", str(runs["done"]), env=env)
    assert r.returncode == 0, r.stderr
    rrd = str(runs["done"] / "run.rrd")
    assert "no display" in r.stdout
    assert f"rerun --bind 127.0.0.1 {rrd}" in r.stdout and f"--serve-web --bind 127.0.0.1 {rrd}" in r.stdout
    assert "foxglove_layout.json" in r.stdout
    line = one_error_line(twin("view", str(runs["failed"]), env=env))  # recorded with --no-rerun
    assert "no run.rrd" in line


def test_foxglove_layout_names_logged_topics_and_fields(runs) -> None:
    from twin.review.log import read_run

    layout = json.loads((ROOT / "twin/assets/foxglove_layout.json").read_text())
    log = read_run(runs["done"])
    panels = layout["configById"]
    kinds = {pid.split("!")[0] for pid in panels}
    assert {"3D", "Plot", "RosOut"} <= kinds
    three_d = next(v for k, v in panels.items() if k.startswith("3D!"))
    assert {"/scene", "/tf"} <= set(three_d["topics"]) <= set(log.topics)
    assert next(v for k, v in panels.items() if k.startswith("RosOut!"))["topicToRender"] == "/log"
    fields = [p["value"] for k, v in panels.items() if k.startswith("Plot!") for p in v["paths"]]
    assert {"/kpi.separation_m", "/kpi.protective_distance_m", "/kpi.safety_range_m"} <= set(fields)
    for f in fields:  # every plotted field is really in the logged /kpi messages
        topic, _, name = f.partition(".")
        assert topic == "/kpi" and name in log.kpi and np.isfinite(log.kpi[name]).all(), f
    # Every panel in the tree has a config and vice versa.
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)


@pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed (/usr/bin/chromium); "
                                                  "CI installs it with `apt-get install -y chromium`")
def test_report_renders_in_headless_chromium(runs, tmp_path) -> None:
    from PIL import Image

    report = runs["failed"] / "review" / "report.html"
    if not report.is_file():
        assert twin("review", str(runs["failed"])).returncode == 0
    shot = tmp_path / "report.png"
    r = subprocess.run([str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                        "--no-first-run", "--disable-background-networking", "--disable-component-update",
                        "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}",
                        "--window-size=1280,2000", report.as_uri()], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    with Image.open(shot) as im:
        px = np.asarray(im.convert("L"), dtype=float)
    assert px.shape == (2000, 1280)
    assert px.var() > 200, px.var()  # text, tables and figures, not a blank page
    # Something dark (text) and the white page both present.
    assert (px < 80).mean() > 0.005 and (px > 240).mean() > 0.3


def test_sample_estimates_weigh_each_sample_by_how_long_it_holds(runs) -> None:
    """/kpi samples are written only while something changes: the safety index re-estimated from them (what
    a log without its final record shows) holds each sample until the next, and lands on the exact value."""
    import numpy as np

    from twin.review.kpis import estimates
    from twin.review.log import read_run

    log = read_run(runs["done"], with_geometry=False)
    exact = summary(runs["done"])["safety_index"]
    k = log.kpi
    plain = float(np.mean(k["safety_range_m"] / np.maximum(k["separation_m"], 1e-3)))
    assert estimates(log)["safety_index"] == pytest.approx(exact, rel=0.02)
    assert abs(plain - exact) > abs(estimates(log)["safety_index"] - exact)
