"""The installable wheel: built from the sources alone, installed (not editable) into a fresh venv, and run from a
folder outside any checkout. Its scenarios, DBC, predictor weights, layouts and the human-motion FMU are package
data and LICENSE and NOTICE its licence files; the FMU was compiled by the wheel's build hook (setup.py), and the
run compiles nothing.

The fresh venv takes the wheel's dependencies from this venv (each one linked in, this project's own editable
install left out), so the test needs no download; the container build (Dockerfile) installs the same wheel with
its dependencies from an index.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
OWN = ("twin", "planner", "drivers", "hrc_errors", "benchmarks", "fmus")
SKIP = (".git", ".venv", "logs", "build", "dist", "tests", "__pycache__", "*.egg-info", ".pytest_cache",
        ".ruff_cache", ".hypothesis")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    if shutil.which(os.environ.get("CC", "gcc")) is None:
        pytest.skip("no C compiler: the wheel's build hook compiles the FMU")
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    # The sources only (no fmus/build/, no venv, no earlier build/ tree): what a fresh clone holds.
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*SKIP), symlinks=True)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                        "-w", str(tmp / "dist"), str(src)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    (whl,) = (tmp / "dist").glob("hrc_twin-*.whl")
    return whl


def test_wheel_carries_the_package_data(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "fmus/build/human_motion.fmu" in names, "the build hook's FMU"
    for data in ("twin/scenarios/toybox.toml", "drivers/screwdriver/screwdriver.dbc", "planner/predictor/cnn_v1.pt",
                 "twin/assets/foxglove_layout.json", "twin/review/template.html", "fmus/human_motion/model.c",
                 "fmus/human_motion/modelDescription.xml"):
        assert data in names, data
    assert not any(n.startswith("tests/") for n in names)
    # The licence and the third-party notice (pyproject's license-files).
    for name in ("LICENSE", "NOTICE"):
        assert any(n.endswith(f".dist-info/licenses/{name}") for n in names), name
    # A compiled library inside: a platform wheel, not py3-none-any.
    assert "none-any" not in wheel.name
    with zipfile.ZipFile(wheel) as zf, zipfile.ZipFile(zf.open("fmus/build/human_motion.fmu")) as fmu:
        assert any(n.startswith("binaries/") and n.endswith(".so") for n in fmu.namelist())


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("venv")
    env_dir = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True, timeout=120)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    ours = Path(sysconfig.get_paths()["purelib"])
    for entry in ours.iterdir():
        name = entry.name
        # click: not a dependency (typer vendors its own); this venv has it for ray only.
        if name.startswith(("__editable__", "hrc_twin", "_hrc_twin", "pip", "click")) or name.split(".")[0] in OWN:
            continue
        (site / name).symlink_to(entry)
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                        "--no-index", str(wheel)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return env_dir


def _clean_env(home: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "HRC_TWIN", "XDG_"))}
    env.update(HOME=str(home), COLUMNS="200")
    return env


def test_installed_twin_runs_outside_the_checkout(venv: Path, tmp_path: Path) -> None:
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = _clean_env(tmp_path / "home")
    py, twin = venv / "bin" / "python", venv / "bin" / "twin"
    where = subprocess.run([str(py), "-c", "import twin, fmus; print(twin.__file__); print(fmus.__file__)"],
                           cwd=work, env=env, capture_output=True, text=True, check=True).stdout.split()
    for f in where:
        assert Path(f).is_relative_to(venv), f"imported from {f}, not the installed wheel"
    r = subprocess.run([str(twin), "fmu", "path"], cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    bad = subprocess.run([str(twin), "run", "--no-such-option"], cwd=work, env=env, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("twin: ") and len(bad.stderr.splitlines()) == 1, bad.stderr
    assert Path(r.stdout.strip()).is_relative_to(venv), "the wheel's own FMU, not a cache or a checkout's"
    r = subprocess.run([str(twin), "run", "-s", "toybox", "--no-rerun", "--quiet"], cwd=work, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    (run,) = (work / "logs").iterdir()
    s = json.loads((run / "summary.json").read_text())
    assert s["finished"] and s["tasks_done"] == 7 and s["violations"] == []
    assert (run / "run.mcap").stat().st_size > 0 and not (run / "run.rrd").exists()
    # Nothing was compiled or cached on the way.
    assert not (tmp_path / "home" / ".cache" / "hrc-twin").exists()


def test_without_the_fmu_a_run_says_how_to_build_it(venv: Path, tmp_path: Path) -> None:
    """An install whose FMU is missing (a wheel built with HRC_TWIN_NO_FMU=1): one line, no silent compile;
    `twin fmu build` then compiles it into the per-user cache, which the next run finds."""
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    env = _clean_env(tmp_path / "home")
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c", "import fmus; print(fmus.__file__)"],
                               cwd=tmp_path, env=env, capture_output=True, text=True, check=True).stdout.strip()).parent
    assert site.is_relative_to(venv)
    shipped = site / "build" / "human_motion.fmu"
    hidden = shipped.with_suffix(".hidden")
    shipped.rename(hidden)
    try:
        r = subprocess.run([str(venv / "bin" / "twin"), "fmu", "path"], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and "twin fmu build" in r.stderr and len(r.stderr.strip().splitlines()) == 1, \
            r.stderr
        assert not (tmp_path / "home" / ".cache").exists()
        r = subprocess.run([str(venv / "bin" / "twin"), "fmu", "build"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        built = Path(r.stdout.strip())
        assert built.is_relative_to(tmp_path / "home" / ".cache" / "hrc-twin") and built.is_file()
        r = subprocess.run([str(venv / "bin" / "twin"), "fmu", "path"], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0 and Path(r.stdout.strip()) == built
    finally:
        hidden.rename(shipped)
