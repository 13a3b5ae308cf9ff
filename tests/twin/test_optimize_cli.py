"""``twin optimize``: files written, front consistent, bad input -> one line and exit 2."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from planner.optim.pareto import dominates
from twin.cli import main


def test_optimize_writes_front_plots_and_report(tmp_path, capsys) -> None:
    out = tmp_path / "rep"
    rc = main(["optimize", "--scenario", "stackelberg_case2", "--population", "6", "--iterations", "3",
               "--runs", "8", "--seed", "1", "--report", str(out)])
    assert rc == 0, capsys.readouterr().err
    for name in ("pareto.json", "pareto.csv", "front.png", "hv.png", "report.md", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    data = json.loads((out / "pareto.json").read_text())
    rows = data["pareto"]
    assert rows and data["meta"]["evaluations"] == 6 * 4
    f = np.array([[r["T_s"], r["S"]] for r in rows])
    for i in range(len(f)):
        for j in range(len(f)):
            assert not dominates(f[i], f[j])
    for r in rows:
        assert sum(r["w_h"]) == pytest.approx(1.0) and sum(r["w_c"]) == pytest.approx(1.0)
    with open(out / "pareto.csv") as fh:
        assert len(list(csv.reader(fh))) == len(rows) + 1
    report = (out / "report.md").read_text()
    assert "001 Table 9" in report and "001 Table 11" in report and "NSGA-II" in report
    summary = json.loads((out / "summary.json").read_text())
    assert summary["table11"]["with"]["ok_pct"] == 100.0  # weights from the front were all feasible


@pytest.mark.parametrize("args, needle", [
    (["--population", "1"], "--population"),
    (["--iterations", "0"], "--iterations"),
    (["--planner", "greedy-v1"], "--planner"),
    (["--workers", "0"], "--workers"),
])
def test_bad_input_is_one_line_and_exit_2(args, needle, tmp_path, capsys) -> None:
    rc = main(["optimize", "--scenario", "stackelberg_case1", "--report", str(tmp_path / "x"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0]


def test_unknown_scenario_is_one_line_and_exit_2(capsys) -> None:
    rc = main(["optimize", "--scenario", "no_such_product"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no_such_product" in err[0]
