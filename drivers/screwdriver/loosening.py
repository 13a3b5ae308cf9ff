"""Loosening model of one screw under the screwdriver: breakaway, then running torque.

The emulator integrates it on a 1 ms device tick. Phases over the spindle angle ``theta``
(degrees since the job started):

1. **Wind-up.** The screw holds; the bit and spindle twist elastically, so the output torque
   grows linearly, ``T = k * theta`` with stiffness ``k`` (0.3-0.6 Nm/deg, chosen: a 1/4" hex
   bit plus gearbox backlash gives a few degrees to reach a few Nm).
2. **Breakaway.** When ``T`` reaches the breakaway torque ``T_b`` the thread lets go. If the
   tool's torque limit is lower than ``T_b`` the tool stops first and reports ``torque_limit``:
   this is why the cobot fails on rusted screws (001 Sec. 3.1.1: "the required operation torque
   is usually greater than the maximum torque exerted by the cobot").
3. **Running.** Torque decays from ``T_b`` to the running (prevailing) torque ``T_r`` over
   ``decay_deg``, ``T = T_r + (T_b - T_r) exp(-(theta - theta_b) / decay_deg)``, with 4 %
   multiplicative noise, until the release angle has been turned after breakaway.

Breakaway draws (chosen, stated so they can be argued with): a normal screw of the tool's class
(M3-M5 steel, tightened to 1.5-3 Nm; clean threads break away at roughly 0.7-0.9 x the tightening
torque) draws ``T_b`` log-normal with median 2.2 Nm, sigma 0.30 -> above 5 Nm in about 0.3 % of
screws. A rusted screw draws median 8.0 Nm, sigma 0.35 (corrosion raising breakaway 2-4 x) ->
within 5 Nm in about 9 % of screws, so the cobot fails on it in most seeds but not all.
``T_r = r * T_b`` with ``r ~ U(0.15, 0.30)``.

Draws are seeded by ``(seed, screw key, condition)``: the same screw in the same run always has
the same breakaway, however often it is tried; the noise of each attempt is seeded by
``(seed, screw key, attempt)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drivers.screwdriver.codec import Condition

BREAKAWAY_MEDIAN_NM = {Condition.NORMAL: 2.2, Condition.RUSTED: 8.0}
BREAKAWAY_SIGMA = {Condition.NORMAL: 0.30, Condition.RUSTED: 0.35}
RUNNING_RATIO = (0.15, 0.30)
STIFFNESS_NM_PER_DEG = (0.3, 0.6)
DECAY_DEG = 20.0
NOISE_REL = 0.04


@dataclass(frozen=True, slots=True)
class ScrewModel:
    """The drawn mechanical properties of one screw."""

    breakaway_nm: float
    running_nm: float
    stiffness_nm_per_deg: float
    condition: Condition


def draw_screw(seed: int, key: int, condition: Condition) -> ScrewModel:
    """Draw one screw's properties, deterministic in ``(seed, key, condition)``."""
    rng = np.random.default_rng([seed, key, int(condition), 0x5C2E])
    tb = float(rng.lognormal(math.log(BREAKAWAY_MEDIAN_NM[condition]), BREAKAWAY_SIGMA[condition]))
    r = float(rng.uniform(*RUNNING_RATIO))
    k = float(rng.uniform(*STIFFNESS_NM_PER_DEG))
    return ScrewModel(breakaway_nm=tb, running_nm=r * tb, stiffness_nm_per_deg=k, condition=condition)


@dataclass(slots=True)
class LooseningState:
    """Mutable state of one job: angle, whether the screw broke loose, where."""

    screw: ScrewModel
    rng: np.random.Generator
    theta_deg: float = 0.0
    broken: bool = False
    theta_break_deg: float = 0.0
    # The torque noise, drawn from ``rng`` in blocks: the same numbers, in the same order, as one draw per
    # tick (a job's generator serves nothing else), without a generator call every millisecond.
    _noise: list[float] = field(default_factory=list)

    @property
    def released_deg(self) -> float:
        """Angle turned since breakaway (0 before)."""
        return self.theta_deg - self.theta_break_deg if self.broken else 0.0

    def advance(self, d_theta_deg: float) -> float:
        """Turn the spindle by ``d_theta_deg`` and return the output torque (Nm) it takes."""
        self.theta_deg += d_theta_deg
        s = self.screw
        if not self.broken:
            torque = s.stiffness_nm_per_deg * self.theta_deg
            if torque < s.breakaway_nm:
                return torque
            self.broken = True
            self.theta_break_deg = self.theta_deg
            return s.breakaway_nm
        decay = math.exp(-self.released_deg / DECAY_DEG)
        base = s.running_nm + (s.breakaway_nm - s.running_nm) * decay
        if not self._noise:
            self._noise = self.rng.standard_normal(256).tolist()[::-1]
        return max(0.0, base * (1.0 + NOISE_REL * self._noise.pop()))
