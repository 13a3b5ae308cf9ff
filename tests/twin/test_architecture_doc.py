"""docs/ARCHITECTURE.md against the code: its component and wiring tables are twin.core.diagram's, its layout of
twin/ is complete and the core imports no app, and the files and names it cites exist."""

from __future__ import annotations

import ast
import importlib
import inspect
import re
from pathlib import Path

import pytest

from twin.core.diagram import SPECS, TWIN_WIRING

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "ARCHITECTURE.md"
TEXT = DOC.read_text(encoding="utf-8")


def table(header: str) -> list[list[str]]:
    """The rows of the markdown table whose header row is ``header`` (cells stripped)."""
    lines = TEXT.splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip() == header]
    assert len(starts) == 1, f"docs/ARCHITECTURE.md: expected one table headed {header!r}, found {len(starts)}"
    rows = []
    for line in lines[starts[0] + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def names(cell: str) -> tuple[str, ...]:
    """`a`, `b` -> ("a", "b"); an em dash for none."""
    if cell in ("—", "-", ""):
        return ()
    out = tuple(x.strip() for x in cell.split(","))
    assert all(re.fullmatch(r"`[^`]+`", x) for x in out), f"names in backticks, comma-separated: {cell!r}"
    return tuple(x.strip("`") for x in out)


# -- the diagram ------------------------------------------------------------------------------------------

def test_the_component_table_is_the_diagrams():
    doc = [(names(c)[0], names(i), names(o), r) for c, i, o, r in table("| component | inputs | outputs | rate |")]
    code = [(s.name, s.inputs, s.outputs, s.rate) for s in SPECS.values()]
    assert [d[0] for d in doc] == [c[0] for c in code], "one row per component of twin.core.diagram.SPECS, in order"
    for d, c in zip(doc, code, strict=True):
        assert d == c, f"docs/ARCHITECTURE.md row {d[0]}: {d} differs from twin.core.diagram.SPECS: {c}"


def test_the_wiring_table_is_twin_wiring():
    doc = [(names(src)[0], dst) for src, dsts in table("| output | feeds |") for dst in names(dsts)]
    assert len(doc) == len(set(doc)), "a wire listed twice"
    assert set(doc) == set(TWIN_WIRING), (f"not in the doc: {sorted(set(TWIN_WIRING) - set(doc))}; "
                                          f"not in TWIN_WIRING: {sorted(set(doc) - set(TWIN_WIRING))}")


def test_the_tables_would_catch_a_new_port(monkeypatch):
    """A port added to SPECS without the doc fails the table check."""
    from dataclasses import replace

    from twin.core import diagram

    grown = dict(SPECS)
    grown["robot"] = replace(SPECS["robot"], outputs=(*SPECS["robot"].outputs, "wrench"))
    monkeypatch.setattr(diagram, "SPECS", grown)
    monkeypatch.setitem(globals(), "SPECS", grown)
    with pytest.raises(AssertionError, match="row robot"):
        test_the_component_table_is_the_diagrams()


# -- the layout -------------------------------------------------------------------------------------------

def layout() -> dict[str, tuple[str, ...]]:
    return {part: names(mods) for part, mods in table("| part | modules |")}


def _modules_of(entry: str) -> list[Path]:
    p = ROOT / "twin" / entry.rstrip("/")
    assert p.exists(), f"docs/ARCHITECTURE.md layout: twin/{entry} does not exist"
    return [p] if p.is_file() else sorted(p.rglob("*.py"))


def _dotted(entry: str) -> str:
    return "twin." + entry.rstrip("/").removesuffix(".py").replace("/", ".")


def test_the_layout_names_every_module_of_twin_once():
    parts = layout()
    assert set(parts) == {"core", "apps"}
    listed = [e for mods in parts.values() for e in mods]
    assert len(listed) == len(set(listed)), "a module in both rows, or twice"
    for e in listed:
        _modules_of(e)
    present = {p.name for p in (ROOT / "twin").glob("*.py") if p.name != "__init__.py"}
    present |= {f"{p.name}/" for p in (ROOT / "twin").iterdir() if p.is_dir() and any(p.glob("*.py"))}
    assert present == set(listed), (f"in twin/ but not in the layout: {sorted(present - set(listed))}; "
                                    f"in the layout but not in twin/: {sorted(set(listed) - present)}")


def test_the_core_imports_no_app():
    parts = layout()
    apps = [_dotted(e) for e in parts["apps"]]
    bad = []
    for entry in parts["core"]:
        for path in _modules_of(entry):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    mods = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
                elif isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                else:
                    continue
                bad += [f"{path.relative_to(ROOT)}:{node.lineno}: imports {m}" for m in mods
                        if any(m == a or m.startswith(a + ".") for a in apps)]
    assert not bad, "\n".join(bad)


# -- what the page cites ----------------------------------------------------------------------------------

PATH = re.compile(r"`((?:twin|planner|drivers|fmus|benchmarks|tests|docs)/[\w./\-]*|components/[\w./]+)`")


def test_the_files_it_names_exist():
    missing = []
    for m in PATH.finditer(TEXT):
        ref = m.group(1)
        path = ROOT / ("twin/core/" + ref if ref.startswith("components/") else ref)
        if "/build/" in ref:  # built, not tracked
            continue
        if not path.exists():
            missing.append(ref)
    assert not missing, f"docs/ARCHITECTURE.md names files that do not exist: {sorted(set(missing))}"


DOTTED = re.compile(r"`((?:twin|planner|drivers)(?:\.[A-Za-z_]\w*)+)(?:\(\))?`")


def _resolve(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


# Keys of twin bench's JSON that read like dotted names.
BENCH_KEYS = {"twin.lockstep", "twin.work"}


def test_the_dotted_names_it_cites_resolve():
    bad = sorted({m.group(1) for m in DOTTED.finditer(TEXT) if m.group(1) not in BENCH_KEYS and not _resolve(m.group(1))})
    assert not bad, f"docs/ARCHITECTURE.md cites names that do not exist: {bad}"


# `Class.member` for the classes this page describes: a class attribute, or one its module sets on self.
CLASSES = {
    "Twin": "twin.core.orchestrator", "Master": "twin.core.master", "RunLogs": "twin.core.runlog", "TaskLedger": "twin.core.components.ledger",
    "HumanComponent": "twin.core.components.human", "RobotComponent": "twin.core.components.robot",
    "SafetyComponent": "twin.core.components.safety", "RecordingComponent": "twin.core.components.recording",
    "PlannerRound": "twin.core.components.round", "Liveness": "twin.core.components.liveness",
    "ScrewdriverLink": "twin.core.components.screwdriver", "SupervisorPort": "twin.core.components.port",
    "Supervision": "twin.live.session", "Cell": "twin.core.cell.scene", "RobotTaskExecutor": "twin.core.cell.task_executor",
    "ScrewdriverEmulator": "drivers.screwdriver.emulator", "MemorySink": "twin.core.recorder.memory",
    "EndReason": "twin.core.components.state", "TwinConfig": "twin.core.config", "BranchOffer": "twin.core.branch",
    "LiveServer": "twin.live.server", "ShareProxy": "twin.live.proxy", "Access": "twin.live.access",
    "McapSink": "twin.core.recorder.mcap_sink", "Kinematics": "twin.core.cell.kinematics",
}
MEMBER = re.compile(r"`(" + "|".join(CLASSES) + r")\.([A-Za-z_]\w*)")


def test_the_members_it_cites_exist():
    bad = []
    for m in MEMBER.finditer(TEXT):
        cls_name, member = m.groups()
        module = importlib.import_module(CLASSES[cls_name])
        cls = getattr(module, cls_name)
        found = any(hasattr(c, member) for c in cls.__mro__)
        if not found:
            sources = [inspect.getsource(importlib.import_module(c.__module__)) for c in cls.__mro__
                       if c.__module__.split(".")[0] in ("twin", "drivers")]
            found = any(re.search(rf"self\.{member}\b", src) for src in sources)
        if not found:
            bad.append(f"{cls_name}.{member}")
    assert not bad, f"docs/ARCHITECTURE.md cites members that do not exist: {sorted(set(bad))}"


# Capitalised names the page cites that are not the project's: foxglove-sdk's client, MuJoCo's data, parameter names.
FOREIGN = {"Client", "MjData", "None", "SR1", "SR2", "T_r", "T_s"}


def test_the_class_names_it_cites_are_defined():
    defined: set[str] = set()
    for room in ("twin", "planner", "drivers", "hrc_errors"):
        for path in (ROOT / room).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ClassDef):
                    defined.add(node.name)
                elif isinstance(node, ast.Assign):
                    defined |= {t.id for t in node.targets if isinstance(t, ast.Name)}
                elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                    defined.add(node.target.id)
    cited = set(re.findall(r"`([A-Z][A-Za-z0-9_]+)`", TEXT))
    assert not cited - defined - FOREIGN, f"docs/ARCHITECTURE.md cites undefined names: {sorted(cited - defined - FOREIGN)}"
