"""The doors open inward: planner/ runs with no simulator, drivers/ never sees the twin."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "planner": {"mujoco", "fmpy", "can", "cantools", "mcap", "mcap_protobuf", "rerun", "pinocchio", "ruckig",
                "twin", "drivers", "foxglove_schemas_protobuf", "benchmarks"},
    "drivers": {"twin", "planner", "benchmarks"},
    # The product never imports the repository's benchmark scripts (they import it).
    "twin": {"benchmarks"},
}
# torch and opencv only where the predictors live.
PREDICTOR_ONLY = {"torch", "cv2"}


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


@pytest.mark.parametrize("room", sorted(FORBIDDEN))
def test_room_imports(room: str) -> None:
    bad = []
    for path in sorted((ROOT / room).rglob("*.py")):
        rel = path.relative_to(ROOT)
        for line, mod in _imports(path):
            if mod in FORBIDDEN[room]:
                bad.append(f"{rel}:{line}: imports {mod}")
            if room == "planner" and mod in PREDICTOR_ONLY and "predictor" not in rel.parts:
                bad.append(f"{rel}:{line}: imports {mod} outside planner/predictor/")
    assert not bad, "\n".join(bad)


def test_checker_catches_a_violation(tmp_path: Path) -> None:
    f = tmp_path / "x.py"
    f.write_text("import mujoco\nfrom twin.cli import app\n")
    assert [m for _, m in _imports(f)] == ["mujoco", "twin"]


def _modules(path: Path) -> list[tuple[int, str]]:
    """Full dotted names of absolute imports (``from twin import cli`` counts as ``twin.cli``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


# The command line's own modules; everything else in twin/ is library code.
CLI_MODULES = {"twin/cli.py"}


def test_library_modules_never_import_the_cli() -> None:
    bad = []
    for path in sorted((ROOT / "twin").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel in CLI_MODULES or rel.startswith("twin/commands/"):
            continue
        bad += [f"{rel}:{line}: imports {mod}" for line, mod in _modules(path) if mod == "twin.cli"]
    assert not bad, "\n".join(bad)


def test_the_error_root_imports_nothing_of_the_project() -> None:
    rooms = {"twin", "planner", "drivers", "benchmarks"}
    bad = [f"{p}:{line}: {mod}" for p in (ROOT / "hrc_errors").rglob("*.py") for line, mod in _imports(p)
           if mod in rooms]
    assert not bad, bad


def test_commands_use_the_error_module() -> None:
    """Commands raise through twin.errors too (twin.cli is the entry point, not a library)."""
    bad = []
    for path in sorted((ROOT / "twin" / "commands").glob("*.py")):
        bad += [f"{path.name}:{line}" for line, mod in _modules(path) if mod in ("twin.cli.fail", "twin.cli")]
    assert not bad, bad


# The simulation core (twin/core) and the apps around it: the core imports none of them.
APPS = ("twin.apps", "twin.live", "twin.review", "twin.experiment", "twin.commands", "twin.perf", "twin.cli")


def test_the_core_imports_no_app() -> None:
    bad = []
    for path in sorted((ROOT / "twin" / "core").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        bad += [f"{rel}:{line}: imports {mod}" for line, mod in _modules(path)
                if any(mod == a or mod.startswith(a + ".") for a in APPS)]
    assert not bad, "\n".join(bad)


def test_the_twin_root_keeps_a_handful_of_modules() -> None:
    """twin/ is the core (twin/core), the apps around it, and at its root only the entry point, the errors and
    the package itself."""
    assert sorted(p.name for p in (ROOT / "twin").glob("*.py")) == ["__init__.py", "cli.py", "errors.py"]
