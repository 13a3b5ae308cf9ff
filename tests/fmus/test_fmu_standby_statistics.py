"""Stand-by direction statistics: noise is realistic, neither zero nor overwhelming.

Over a few hundred seeded tasks in random layouts, the 8-direction class of
each stand-by move is compared with the class an independent reimplementation
of the 000 Sec. III-A rules predicts.  At the default noise the agreement must
lie in [0.80, 0.95] (the FMU is tuned for about 0.87: 5 deg heading noise, 4 %
off-script moves); without noise it is exact, and with overwhelming noise it
falls toward chance (1/8).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from twin.core.components.human import HumanFMU

COMFORT = 0.30  # comfort_distance default
N_TASKS = 400


def sector(angle: float) -> int:
    """000 Fig. 5b: sector k covers [45k - 22.5, 45k + 22.5) deg from +x, counter-clockwise."""
    return int(math.floor(((math.degrees(angle) + 22.5) % 360.0) / 45.0)) % 8


def intended(hand: np.ndarray, robot: np.ndarray, hint: np.ndarray) -> int:
    away = hand - robot
    if np.linalg.norm(away) < COMFORT:  # 000 Case I: robot angle + pi
        return sector(math.atan2(away[1], away[0]))
    if np.linalg.norm(hint) > 0:  # 000 Case II: mean direction of the unfinished tasks
        return sector(math.atan2(hint[1], hint[0]))
    return sector(math.atan2(away[1], away[0]))


def run_tasks(fmu: Path, seed: int, params: dict | None = None) -> tuple[float, dict]:
    rng = np.random.default_rng(seed)
    hits = 0
    rules: dict[int, int] = {}
    offscript = 0
    with HumanFMU(fmu, "stats", {"seed": seed, **(params or {})}) as h:
        t = 0.0
        step = 20.0  # events are exact inside a step: one step covers reach, work and drift
        for k in range(N_TASKS):
            target = np.array([rng.uniform(0.2, 0.9), rng.uniform(-0.4, 0.4), 0.02])
            if rng.uniform() < 0.5:  # robot near the task half of the time (Case I)
                robot = target + np.array([*rng.normal(0.0, 0.12, 2), 0.1])
            else:
                robot = np.array([rng.uniform(0.0, 1.0), rng.uniform(-0.5, 0.5), 0.3])
            a = rng.uniform(-math.pi, math.pi)
            hint = np.array([math.cos(a), math.sin(a)]) if rng.uniform() < 0.85 else np.zeros(2)
            h.set_inputs(target=tuple(target), robot=tuple(robot), hint=tuple(hint), command=1, work_time=0.5)
            h.do_step(k * step, step)
            o = h.outputs()
            assert o.tasks_done == k + 1 and o.state == 0 and o.standby_count == k + 1
            expect = intended(target, robot, hint)
            assert o.standby_intended == expect
            d = np.array(o.standby[:2]) - target[:2]
            actual = sector(math.atan2(d[1], d[0]))
            assert actual == o.standby_direction
            hits += actual == expect
            rules[o.standby_rule] = rules.get(o.standby_rule, 0) + 1
            offscript += o.standby_offscript
            t += step
    return hits / N_TASKS, {"rules": rules, "offscript": offscript / N_TASKS}


def test_default_noise_in_band(fmu: Path) -> None:
    frac, info = run_tasks(fmu, seed=2024)
    assert 0.80 <= frac <= 0.95, (frac, info)
    assert info["rules"].get(1, 0) > 50 and info["rules"].get(2, 0) > 50  # both 000 cases exercised
    assert 0.005 < info["offscript"] < 0.10


@pytest.mark.parametrize("seed", [1, 77])
def test_band_holds_for_other_seeds(fmu: Path, seed: int) -> None:
    frac, _ = run_tasks(fmu, seed=seed)
    assert 0.80 <= frac <= 0.95


def test_noise_free_matches_rules_exactly(fmu: Path) -> None:
    frac, info = run_tasks(fmu, seed=5, params={"direction_noise": 0.0, "offscript_probability": 0.0})
    assert frac == 1.0 and info["offscript"] == 0.0


def test_overwhelming_noise_is_near_chance(fmu: Path) -> None:
    frac, _ = run_tasks(fmu, seed=5, params={"direction_noise": 3.0, "offscript_probability": 0.0})
    assert frac < 0.30
