"""Property test: random commands and step sizes keep the hand finite and inside the workspace."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from twin.core.components.human import HumanFMU, fmu_path

WS_MIN = (-0.30, -0.90, 0.0)  # modelDescription.xml defaults
WS_MAX = (1.30, 0.90, 1.00)
FMU = fmu_path()

coord = st.floats(-10.0, 10.0, allow_nan=False)
near = st.floats(-0.5, 1.5, allow_nan=False)
action = st.fixed_dictionaries(
    {
        "h": st.floats(1e-4, 3.0, allow_nan=False),
        "command": st.integers(0, 2),
        "target": st.tuples(st.one_of(near, coord), st.one_of(near, coord), st.one_of(near, coord)),
        "work_time": st.floats(0.0, 10.0, allow_nan=False),
        "condition": st.integers(0, 1),
        "robot": st.tuples(near, near, near),
        "hint": st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
    }
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actions=st.lists(action, min_size=1, max_size=40), seed=st.integers(-(2**31), 2**31 - 1))
def test_hand_stays_finite_and_in_workspace(actions: list[dict], seed: int) -> None:
    with HumanFMU(FMU, "prop", {"seed": seed}) as fmu:
        n_t = 0.0  # the master's clock: sum of the step sizes so far, recomputed exactly below
        done = 0
        times = [0.0]
        for a in actions:
            h = a.pop("h")
            fmu.set_inputs(**a)
            fmu.do_step(n_t, h)
            times.append(h)
            n_t = math.fsum(times)
            o = fmu.outputs()
            for i, v in enumerate(o.hand):
                assert math.isfinite(v)
                assert WS_MIN[i] <= v <= WS_MAX[i]
            for i, v in enumerate(o.standby):
                assert WS_MIN[i] <= v <= WS_MAX[i]
            assert o.hand_z >= 0.0
            assert math.isfinite(o.hand_speed_now) and o.hand_speed_now >= 0.0
            assert o.state in (0, 1, 2, 3)
            assert o.safety_range in (0.15, 0.25)
            assert 0 <= o.standby_direction <= 7
            assert o.tasks_done >= done
            done = o.tasks_done
