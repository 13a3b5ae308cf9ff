"""The twin's results, held: 48 deterministic summaries and the per-topic MCAP hashes of three runs.

``benchmarks/golden.py`` recorded them; a change to the core that moves any decision, KPI or logged payload
fails here and names the first difference. Re-record only for a deliberate change of results
(``python benchmarks/golden.py --write tests/twin/data/golden.json``) and say why in the commit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "twin" / "data" / "golden.json"
sys.path.insert(0, str(ROOT / "benchmarks"))
import golden  # noqa: E402

RECORDED = json.loads(GOLDEN.read_text())


def test_golden_covers_every_shipped_scenario():
    keys = set(RECORDED["summaries"])
    assert keys == {f"{s}/{p}/{m}" for s in golden.shipped() for p in golden.PLANNERS for m in ("event", "lockstep")}
    assert len(keys) == 48


@pytest.mark.parametrize("scenario", golden.shipped())
def test_summaries_unchanged(scenario):
    for planner in golden.PLANNERS:
        for lockstep in (False, True):
            key = f"{scenario}/{planner}/{'lockstep' if lockstep else 'event'}"
            now = json.loads(json.dumps(golden.summary(scenario, planner, lockstep)))
            diff = golden.first_difference(RECORDED["summaries"][key], now)
            assert diff is None, f"{key}: {diff}"


@pytest.mark.parametrize("scenario", golden.MCAP_SCENARIOS)
def test_mcap_topics_unchanged(scenario):
    diff = golden.first_difference(RECORDED["mcap_topics"][scenario], golden.topic_hashes(scenario))
    assert diff is None, f"{scenario}: {diff}"


def test_first_difference_names_the_place():
    assert golden.first_difference({"a": [1, {"b": 2}]}, {"a": [1, {"b": 3}]}) == "/a[1]/b: recorded 2, now 3"
    assert golden.first_difference({"a": 1}, {"a": 1}) is None
