"""Scenario loading and validation: every problem one line, all at once."""

from __future__ import annotations

import copy
import math
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from twin.core.scenario import SCENARIO_DIR, ScenarioError, find_cycle, from_dict, load, shipped_names


def _base() -> dict:
    return tomllib.loads((SCENARIO_DIR / "toybox.toml").read_text())


def _problems(data: dict) -> list[str]:
    with pytest.raises(ScenarioError) as exc:
        from_dict(data, "t.toml")
    return exc.value.problems


@pytest.mark.parametrize("name", shipped_names())
def test_shipped_scenarios_load(name: str) -> None:
    sc = load(name)
    assert sc.product.tasks
    ids = [t.id for t in sc.product.tasks]
    assert len(ids) == len(set(ids))


def test_toybox_matches_000_rules() -> None:
    p = load("toybox").product
    assert set(p.task("4").after) == {"1", "2", "3"}  # Rule I
    for k in ("5", "6", "7"):
        assert p.task(k).after == ("4",)  # Rule II
    assert [t.id for t in p.tasks if t.hazardous] == ["7"]


def test_hdd_structure() -> None:
    p = load("hdd").product
    assert len(p.tasks) == 14
    assert [t.id for t in p.tasks if t.hazardous] == ["2"]
    assert {t.module for t in p.tasks} == {"Actuator", "Platter", "Chip"}


def test_product_pose_moves_tasks() -> None:
    data = _base()
    a = from_dict(copy.deepcopy(data)).product.task("1").position
    data["cell"]["product_pose"] = [0.45, 0.1, 0.0, 90.0]
    b = from_dict(data).product.task("1").position
    # 90 degrees about z: (x, y) -> (-y, x) in the product frame, then shifted.
    # Screw 1 at (0.01, 0.06) in the toybox frame (toybox.toml).
    assert b[0] == pytest.approx(0.45 - 0.06) and b[1] == pytest.approx(0.1 + 0.01)
    assert a != b


def test_cycle_reported_on_one_line() -> None:
    data = _base()
    data["task"][0]["after"] = ["4"]  # 1 after 4, 4 after 1
    probs = _problems(data)
    cyc = [p for p in probs if "precedence cycle" in p]
    assert len(cyc) == 1 and "\n" not in cyc[0]
    assert "1 -> 4 -> 1" in cyc[0] or "4 -> 1 -> 4" in cyc[0]


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda d: d["task"][1].update(id="1"), "1.id: duplicate id"),
        (lambda d: d["task"][3].update(after=["99"]), "4.after: unknown task id '99'"),
        (lambda d: d["task"][0].update(human_time=-1.0), "1.human_time: must be >= 0"),
        (lambda d: d["task"][0].update(robot_time=float("nan")), "1.robot_time: must be finite"),
        (lambda d: d["task"][0].update(position=[5.0, 0.0, 0.1]), "1.position: off the table"),
        (lambda d: d["task"][0].update(position=[0.95, 0.55, 0.1]), "1.position: beyond the UR5's reach"),
        (lambda d: d["task"][0].update(colour="red"), "1.colour: unknown key"),
        (lambda d: d["task"][0].update(kind="bolt"), "1.kind: expected one of screw, part"),
        (lambda d: d["task"][0].update(hazardous="yes"), "1.hazardous: expected true or false"),
        (lambda d: d["task"][6].update(condition="rusted"), "7.hazardous: nobody may do this task"),
        (lambda d: d["cell"].update(hand_speed=0), "cell.hand_speed: must be >= 1e-06"),
        (lambda d: d["cell"].update(warp=1), "cell.warp: unknown key"),
        (lambda d: d.update(extra={}), "file.extra: unknown key"),
        (lambda d: d["task"][0].pop("name"), "1.name: missing"),
        (lambda d: d["task"][0].update(chance_of_failure=[0.5, 0.2]), "1.chance_of_failure: expected 0 <= low"),
        (lambda d: d["task"][0].update(contacts={"2": {"w+": "thread"}}), "1.contacts: 2: unknown direction"),
    ],
)
def test_each_problem_names_task_and_field(mutate, needle: str) -> None:
    data = _base()
    mutate(data)
    probs = _problems(data)
    assert any(needle in p for p in probs), probs
    assert all(p.startswith("t.toml: ") for p in probs)


def test_all_problems_at_once() -> None:
    data = _base()
    data["task"][0]["human_time"] = -2
    data["task"][2]["kind"] = "nail"
    data["cell"]["sr1"] = -1
    assert len(_problems(data)) >= 3


def test_find_cycle_none_on_dag() -> None:
    assert find_cycle(list(load("hdd").product.tasks)) is None


# --- property tests -----------------------------------------------------------------------

@st.composite
def products(draw):
    n = draw(st.integers(1, 9))
    tasks = []
    for i in range(n):
        after = draw(st.lists(st.integers(0, i - 1), unique=True, max_size=3)) if i else []
        kind = draw(st.sampled_from(["screw", "part"]))
        rusted = draw(st.booleans())
        hazardous = draw(st.booleans()) and not rusted
        tasks.append({
            "id": f"T{i}",
            "name": f"task {i}",
            "kind": kind,
            "position": [draw(st.floats(-0.2, 0.2)), draw(st.floats(-0.2, 0.2)), draw(st.floats(0.0, 0.2))],
            "condition": "rusted" if rusted else "normal",
            "hazardous": hazardous,
            "human_time": draw(st.floats(0.0, 30.0)),
            "robot_time": draw(st.floats(0.0, 30.0)),
            "after": [f"T{j}" for j in after],
        })
    return {"product": {"name": "random"}, "cell": {"product_pose": [0.45, 0.0, 0.0, 0.0]}, "task": tasks}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(products())
def test_random_valid_products_load(data) -> None:
    p = from_dict(data).product
    assert len(p.tasks) == len(data["task"])


CORRUPTIONS = [
    ("human_time", -1.0, "must be >= 0"),
    ("robot_time", math.nan, "must be finite"),
    ("position", [0.1, 0.1], "expected a list of 3 numbers"),
    ("kind", "gear", "expected one of"),
    ("after", ["nope"], "unknown task id"),
    ("condition", "bent", "expected one of"),
    ("bogus", 1, "unknown key"),
]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(products(), st.data())
def test_random_corruptions_are_rejected(data, pick) -> None:
    i = pick.draw(st.integers(0, len(data["task"]) - 1))
    field, value, needle = pick.draw(st.sampled_from(CORRUPTIONS))
    data["task"][i][field] = value
    probs = _problems(data)
    assert any(p.startswith(f"t.toml: T{i}.{field}: ") and needle in p for p in probs), probs
