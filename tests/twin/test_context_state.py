"""The components keep no run state of their own: what a run changes lives in the records its Context holds."""

from __future__ import annotations

import numpy as np
import pytest

from twin.core.config import resolve
from twin.core.context import RunRecord, record_of
from twin.core.orchestrator import Twin


def _fingerprint(v):
    """What an attribute is: the object, and for a container or an array its content."""
    if isinstance(v, np.ndarray):
        return id(v), v.tobytes()
    if isinstance(v, (list, dict, set, tuple)):
        return id(v), repr(v)
    return id(v), v if isinstance(v, (int, float, str, bool, type(None))) else None


def _components(twin) -> dict:
    out = dict(twin.diagram.systems)
    out.update(watchdog=twin.liveness.watchdog, ladder=twin.liveness.ladder)
    return out


@pytest.mark.parametrize("scenario", ["hdd", "product_c"])
def test_a_run_changes_no_component_attribute_only_the_context(scenario) -> None:
    """Every attribute the components hold outside their run-state record is the same object with the same
    content after a whole run (stops, step-asides, CAN jobs, failures) as before it; the records changed."""
    sc, cfg = resolve(scenario, planner="greedy-v1", logging=False)
    twin = Twin(sc, cfg)
    twin.keep_open = True  # the buses stay open: closing them is not the run
    try:
        comps = _components(twin)
        before = {k: {a: _fingerprint(v) for a, v in vars(c).items() if a != "_run"} for k, c in comps.items()}
        records = {k: repr({a: _fingerprint(v) for a, v in vars(record_of(c)).items()})
                   for k, c in comps.items() if "_run" in vars(c)}
        s = twin.run()
        assert s["finished"]
        for k, c in comps.items():
            changed = sorted(a for a, v in vars(c).items() if a != "_run" and before[k].get(a) != _fingerprint(v))
            assert not changed, f"{k} keeps run state of its own: {changed}"
        moved = [k for k, c in comps.items() if "_run" in vars(c)
                 and repr({a: _fingerprint(v) for a, v in vars(record_of(c)).items()}) != records[k]]
        assert {"human", "robot", "screwdriver", "safety", "liveness", "watchdog"} <= set(moved)
    finally:
        twin.close()


def test_the_context_holds_each_components_record() -> None:
    sc, cfg = resolve("toybox", logging=False)
    twin = Twin(sc, cfg)
    try:
        ctx = twin._ctx()
        for name, comp in (("human", twin.human), ("robot", twin.robot), ("link", twin.link),
                           ("safety", twin.safety), ("liveness", twin.liveness), ("recording", twin.recording),
                           ("watchdog", twin.liveness.watchdog), ("ladder", twin.liveness.ladder)):
            record = ctx.records[name]
            assert isinstance(record, RunRecord) and record is record_of(comp)
            assert set(vars(record)) == set(type(comp).RUN_STATE), name
        # A component's state attribute is a view onto its record: writing one writes the other.
        twin.safety.override = 0.25
        assert ctx.records["safety"].override == 0.25 and "override" not in vars(twin.safety)
    finally:
        twin.close()
