"""The one plugin loader (planner.plugins.load) behind the planner, predictor and sink registries: the same
one-line messages for an unknown id and for a plugin that fails to load, in each registry's error class."""

from __future__ import annotations

import pytest

from planner import plugins, registry
from planner import predictor as predictors
from planner.predictor import PredictorError, make_predictor
from planner.registry import PlannerError, load_class
from twin.core import recorder
from twin.core.recorder import SinkError, make_sink


def test_load_resolves_module_attr() -> None:
    assert plugins.load("hrc_twin.no-such-group", "x", {"x": "planner.plugins:load"}, "thing") is plugins.load


def test_unknown_and_broken_messages() -> None:
    builtin = {"b": "planner.plugins:load", "a": "planner.does_not_exist:X"}
    with pytest.raises(LookupError) as e:
        plugins.load("hrc_twin.no-such-group", "z", builtin, "thing")
    assert str(e.value) == "unknown thing 'z'; known: a, b"
    with pytest.raises(KeyError) as e:
        plugins.load("hrc_twin.no-such-group", "z", builtin, "thing", KeyError, order=list)
    assert e.value.args == ("unknown thing 'z'; known: b, a",)
    with pytest.raises(LookupError) as e:
        plugins.load("hrc_twin.no-such-group", "a", builtin, "thing")
    assert str(e.value) == ("thing plugin 'a' (planner.does_not_exist:X) failed to load: "
                            "No module named 'planner.does_not_exist'")
    assert isinstance(e.value.__cause__, ModuleNotFoundError)
    with pytest.raises(LookupError, match=r"^thing plugin 'c' \(planner.plugins:nothing\) failed to load: .*nothing"):
        plugins.load("hrc_twin.no-such-group", "c", {"c": "planner.plugins:nothing"}, "thing")


def test_each_registry_keeps_its_messages(monkeypatch) -> None:
    planners = ", ".join(registry.available_planners())
    with pytest.raises(PlannerError) as e:
        load_class("nope-v1")
    assert str(e.value) == f"unknown planner 'nope-v1'; known: {planners}"
    with pytest.raises(PredictorError) as e:
        make_predictor("oracle")
    assert str(e.value) == f"unknown predictor 'oracle'; known: {', '.join(predictors.known_predictors())}"
    assert predictors.known_predictors()[:3] == ["none", "rule-v1", "cnn-v1"]
    with pytest.raises(SinkError) as e:
        make_sink("parquet", None, None)  # type: ignore[arg-type]
    assert str(e.value) == f"unknown sink 'parquet'; known: {', '.join(recorder.available_sinks())}"

    monkeypatch.setitem(predictors.BUILTIN, "broken-v1", "planner.does_not_exist:make")
    with pytest.raises(PredictorError, match=r"^predictor plugin 'broken-v1' \(planner.does_not_exist:make\) failed "
                                             r"to load: No module named"):
        make_predictor("broken-v1")
    monkeypatch.setitem(recorder.BUILTIN, "broken", "twin.does_not_exist:make")
    with pytest.raises(SinkError, match=r"^sink plugin 'broken' \(twin.does_not_exist:make\) failed to load: No mod"):
        make_sink("broken", None, None)  # type: ignore[arg-type]
