"""A bounded hypothesis sample of generated products in the co-simulated twin: every run finishes or ends
with a declared reason, and none reaches max_sim_time while nobody moves."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from twin.apps.generate import FAMILIES, generate_product
from twin.core.orchestrator import Twin, TwinConfig


@settings(max_examples=4, deadline=None, derandomize=True)
@given(family=st.sampled_from(sorted(FAMILIES)), n=st.integers(5, 10), seed=st.integers(0, 10_000),
       planner=st.sampled_from(["greedy-v1", "rhc-v1", "stackelberg-v1"]))
def test_generated_products_in_the_twin_finish_or_say_why(family: str, n: int, seed: int, planner: str) -> None:
    sc = generate_product(family, n, seed)
    s = Twin(sc, TwinConfig(planner=planner, seed=seed, logging=False, rerun=False, max_sim_time=900.0)).run()
    assert s["end_reason"] in ("finished", "deadlock", "blocked"), s["end_reason"]
    assert s["finished"] == (s["end_reason"] == "finished")
    if s["end_reason"] == "deadlock":
        assert s["deadlock"]["blocker"] and s["deadlock"]["reason"]
    assert s["sim_time_s"] < 900.0
