"""The FMU builds idempotently, validates cleanly and declares what the C code implements."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fmpy.model_description import read_model_description
from fmpy.validation import validate_fmu

from twin.core.components.human import (
    ANTHROPOMETRY_NAMES,
    BODY_OUTPUT_NAMES,
    INPUT_NAMES,
    PARAMETER_NAMES,
    REPO_ROOT,
    HumanOutputs,
    Posture,
)

BUILD = REPO_ROOT / "fmus" / "build.py"
FMPY_CLI = Path(sys.executable).with_name("fmpy")


def test_fmpy_validate_cli_reports_nothing(fmu: Path) -> None:
    cli = [str(FMPY_CLI)] if FMPY_CLI.is_file() else [sys.executable, "-m", "fmpy"]
    res = subprocess.run([*cli, "validate", str(fmu)], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.strip() == "No problems found."


def test_validate_fmu_returns_no_problems(fmu: Path) -> None:
    assert validate_fmu(str(fmu)) == []


def test_archive_layout(fmu: Path) -> None:
    names = set(zipfile.ZipFile(fmu).namelist())
    assert "modelDescription.xml" in names
    assert "binaries/linux64/human_motion.so" in names
    for src in ("model.c", "model.h", "prng.h", "fmi2_cs.c", "buildDescription.xml"):
        assert f"sources/{src}" in names


def test_rebuild_is_idempotent(fmu: Path) -> None:
    before = hashlib.sha256(fmu.read_bytes()).hexdigest()
    res = subprocess.run([sys.executable, str(BUILD)], capture_output=True, text=True, check=True)
    assert "up to date" in res.stdout
    assert hashlib.sha256(fmu.read_bytes()).hexdigest() == before


def test_missing_compiler_is_one_clear_line(tmp_path: Path) -> None:
    env = dict(os.environ, CC=str(tmp_path / "no-such-gcc"))
    res = subprocess.run([sys.executable, str(BUILD), "--force"], capture_output=True, text=True, env=env)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "gcc not found" in lines[0] and "Traceback" not in res.stderr


def test_interface_names(fmu: Path) -> None:
    md = read_model_description(str(fmu))
    by_causality: dict[str, set[str]] = {}
    for v in md.modelVariables:
        by_causality.setdefault(v.causality, set()).add(v.name)
    assert md.coSimulation.modelIdentifier == "human_motion"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert by_causality["input"] == set(INPUT_NAMES)
    assert by_causality["output"] == set(HumanOutputs._fields) | set(BODY_OUTPUT_NAMES) | set(Posture._fields)
    assert by_causality["parameter"] == set(PARAMETER_NAMES)
    assert by_causality["calculatedParameter"] == set(ANTHROPOMETRY_NAMES)


def test_start_values_match_the_binary(fmu: Path, make_raw: Any) -> None:
    """Every input and parameter reads back, before initialisation, as its declared start value."""
    md = read_model_description(str(fmu))
    raw = make_raw()
    raw.slave.reset()
    for v in md.modelVariables:
        if v.causality in ("input", "parameter"):
            got = raw.get(v.name)[0]
            assert got == pytest.approx(float(v.start), abs=1e-15), v.name
    raw.slave.enterInitializationMode()
    raw.slave.exitInitializationMode()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_sources_recompile_with_fmpy(fmu: Path, tmp_path: Path) -> None:
    """The sources/ folder is complete: fmpy can rebuild the binary from it alone."""
    from fmpy import extract, simulate_fmu
    from fmpy.build import build_platform_binary

    src_only = tmp_path / "src_only.fmu"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(src_only, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    unzipdir = Path(extract(str(src_only), unzipdir=str(tmp_path / "x")))
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipdir, tmp_path / "build", cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    assert (unzipdir / "binaries" / "linux64" / "human_motion.so").is_file()
    r = simulate_fmu(str(unzipdir), stop_time=1.0, output=["hand_x"])
    assert r["hand_x"][-1] == pytest.approx(0.75)
