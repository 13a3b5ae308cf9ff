"""Property tests over ``twin generate``'s families: every registered planner, driven by hypothesis."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.check import check_planner
from planner.registry import available_planners
from planner.rules import RULE_KINDS
from twin.apps.generate import FAMILIES, generate, generate_product

families = st.sampled_from(sorted(FAMILIES))
sizes = st.integers(5, 30)
seeds = st.integers(0, 2**31 - 1)


@settings(max_examples=40, deadline=None)
@given(family=families, n=st.integers(5, 60), seed=seeds)
def test_every_generated_file_is_valid_and_says_what_it_is(family: str, n: int, seed: int) -> None:
    text = generate(family, n, seed)
    assert text == generate(family, n, seed)  # same arguments, same bytes
    head = text.splitlines()[:3]
    assert f"family = {family}; seed = {seed}; tasks = {n}" in head[1] and head[2].startswith("# parameters: ")
    sc = generate_product(family, n, seed)
    product = sc.product
    assert len(product.tasks) == n
    cell = product.cell
    for t in product.tasks:
        x, y, _ = t.position
        assert abs(x - cell.table_center[0]) <= cell.table_size[0] / 2 and abs(y - cell.table_center[1]) <= \
            cell.table_size[1] / 2


@pytest.mark.parametrize("planner_id", available_planners(evaluator=True))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(family=families, n=sizes, seed=seeds)
def test_every_planner_finishes_generated_products_within_the_rules(planner_id: str, family: str, n: int,
                                                                  seed: int) -> None:
    """Finished, and zero precedence, alternative, ability, out_of_range, hazardous_to_human and rusted_to_robot
    violations; separation only where the planner's paper allows it (keeps_separation = False), counted."""
    product = generate_product(family, n, seed).product
    report = check_planner(planner_id, [product], seeds=(seed % 3,), determinism=False)
    assert not {k for k in report.violations if k in {r.value for r in RULE_KINDS}}
    assert report.runs == 0 or report.end_reasons == {"finished": 1}
