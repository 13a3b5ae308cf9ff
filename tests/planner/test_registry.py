"""The planner registry: versioned ids from the entry-point group, lazy imports, named failures."""

from __future__ import annotations

from importlib.metadata import entry_points

import pytest

from planner import registry
from planner.base import Planner
from planner.registry import GROUP, PlannerError, available_planners, load_class, make


def test_ids_come_from_the_entry_point_group() -> None:
    declared = {ep.name for ep in entry_points(group=GROUP)}
    assert {"greedy-v1", "random-v1", "rhc-v1", "stackelberg-v1", "nongame-v1", "mohgwo-v1", "fixed-plan-v1",
            "fdsp-v1"} <= declared
    assert declared <= set(available_planners())
    # In-tree fallbacks and the installed metadata agree, so a source checkout sees the same planners.
    for ep in entry_points(group=GROUP):
        if ep.name in registry.BUILTIN:
            assert registry.BUILTIN[ep.name] == ep.value


def test_every_planner_satisfies_the_protocol() -> None:
    for pid in available_planners():
        assert isinstance(load_class(pid)(), Planner), pid


def test_unknown_id_lists_the_known_ones() -> None:
    with pytest.raises(PlannerError, match="unknown planner 'nope-v1'.*greedy-v1"):
        make("nope-v1")


def test_a_broken_plugin_is_named(monkeypatch) -> None:
    monkeypatch.setitem(registry.BUILTIN, "broken-v1", "planner.does_not_exist:Planner")
    with pytest.raises(PlannerError, match=r"planner plugin 'broken-v1' \(planner.does_not_exist:Planner\) failed"):
        load_class("broken-v1")
    # The others still load: plugins are imported lazily, one at a time.
    assert load_class("greedy-v1").id == "greedy-v1"
