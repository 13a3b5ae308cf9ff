"""The FMU benchmark runs and reports what `twin bench` reads (no timing assertions)."""

from __future__ import annotations

import json
import subprocess
import sys

from twin.core.components.human import REPO_ROOT


def test_bench_round_trip_json() -> None:
    res = subprocess.run(
        [sys.executable, str(REPO_ROOT / "benchmarks" / "bench_fmu.py"), "--json", "-n", "200", "--repeats", "1"],
        capture_output=True,
        text=True,
        check=True,
    )
    r = json.loads(res.stdout)
    assert r["n"] == 200
    for key in ("ctypes_us", "fmu2slave_us", "human_fmu_us"):
        assert r[key] > 0
    # The ratio divides the two times of this same run (each rounded to 3 decimals in the report).
    assert abs(r["human_fmu_vs_fmu2slave"] - r["human_fmu_us"] / r["fmu2slave_us"]) < 0.01


def test_bench_rejects_bad_n() -> None:
    res = subprocess.run(
        [sys.executable, str(REPO_ROOT / "benchmarks" / "bench_fmu.py"), "-n", "0"], capture_output=True, text=True
    )
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "must be >= 1" in res.stderr
