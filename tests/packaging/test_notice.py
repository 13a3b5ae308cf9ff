"""LICENSE and NOTICE: every asset directory the wheel or an image ships is named in NOTICE, and both files go
into the wheel and the images. Reads pyproject.toml, the Dockerfile and the tracked files only (no build): a new
package-data directory, a new directory copied into an image or a new robot kept in the image's venv fails here
until NOTICE says what it is and whose."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOTICE = (ROOT / "NOTICE").read_text(encoding="utf-8")
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
DOCKERFILE = (ROOT / "Dockerfile").read_text(encoding="utf-8")
# Package markers, not assets.
MARKERS = {"py.typed"}


def _tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [Path(p) for p in out.split("\0") if p]


def _package_data_dirs() -> set[str]:
    """The folders (relative to the checkout) holding a file that pyproject's package-data ships."""
    tracked = _tracked()
    dirs = set()
    for package, patterns in PYPROJECT["tool"]["setuptools"]["package-data"].items():
        base = Path(*package.split("."))
        for pattern in patterns:
            for f in tracked:
                if f.name not in MARKERS and f.is_relative_to(base) and f.relative_to(base).match(pattern):
                    dirs.add(f.parent.as_posix())
    return dirs


def _image_stages() -> str:
    """The Dockerfile from the runtime stage on: the stages an image is made of (builder stages are not shipped)."""
    return DOCKERFILE[DOCKERFILE.index("AS runtime"):]


def _copied_from_context() -> set[str]:
    """What the image stages COPY from the build context (not ``--from`` another stage)."""
    paths = set()
    for line in _image_stages().splitlines():
        m = re.match(r"COPY\s+((?:--\S+\s+)*)(.+)$", line.strip())
        if m is None or "--from=" in m.group(1):
            continue
        paths.update(m.group(2).split()[:-1])
    return paths


def _script(rel: str):
    """A checkout script (not a package module) imported by path."""
    spec = importlib.util.spec_from_file_location(Path(rel).stem, ROOT / rel)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _named(path: str) -> bool:
    return re.search(rf"(^|\s){re.escape(path.rstrip('/'))}/(\s|$)", NOTICE, re.M) is not None


def test_every_package_data_directory_is_named_in_notice() -> None:
    dirs = _package_data_dirs()
    assert {"twin/scenarios", "planner/predictor", "planner/data", "twin/assets"} <= dirs, dirs
    missing = sorted(d for d in dirs if not _named(d))
    assert not missing, f"shipped in the wheel, not named in NOTICE: {missing}"


def test_the_fmu_the_build_hook_adds_is_named_in_notice() -> None:
    build = _script("fmus/build.py")
    assert _named(build.BUILD_DIR.relative_to(ROOT).as_posix())


def test_every_directory_an_image_copies_is_named_in_notice() -> None:
    copied = _copied_from_context()
    assert {"sweeps", "LICENSE", "NOTICE"} <= copied, copied
    missing = sorted(p for p in copied if (ROOT / p).is_dir() and not _named(p))
    assert not missing, f"copied into the images, not named in NOTICE: {missing}"
    for f in (p for p in copied if (ROOT / p).is_file()):
        assert f in ("LICENSE", "NOTICE") or f in NOTICE, f"copied into the images, not named in NOTICE: {f}"


def test_third_party_material_of_the_images_is_named_in_notice() -> None:
    slim = _script("docker/slim_venv.py")
    for robot in slim.ROBOTS_KEPT:
        assert _named(f"robots/{robot}"), f"the images' venv keeps example-robot-data's {robot}"
    if "rerun_cli" in _image_stages():
        assert _named("/opt/rerun_cli")


def test_license_and_notice_ship_in_the_wheel_and_the_images() -> None:
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").split()[:4] == ["Apache", "License", "Version", "2.0,"]
    project = PYPROJECT["project"]
    assert project["license"] == "Apache-2.0"
    assert {"LICENSE", "NOTICE"} <= set(project["license-files"])
    assert re.search(r"^COPY LICENSE NOTICE /usr/share/doc/hrc-twin/$", _image_stages(), re.M)
